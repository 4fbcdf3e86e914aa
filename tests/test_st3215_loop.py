# No driver call holds the event loop for more than one transaction: another
# task runs between any two bus transactions, through scans, retries, drains,
# id changes and mode changes (CPython: the VM's scheduler is not fair enough
# to observe this).
import asyncio

from esp32motor.errors import CommandError
from esp32motor.st3215.bus import Bus
from esp32motor.st3215.driver import Driver
from simulator.stbus_model import VirtualBus, VirtualStream


class Recorder:
    def __init__(self, bus, log):
        self.bus, self.log = bus, log

    def start(self, tx, rx, n):
        self.log.append("T")
        return self.bus.start(tx, rx, n)

    def poll(self, slice_us):
        return self.bus.poll(slice_us)


def test_every_transaction_gives_the_loop_back():
    log = []
    vbus = VirtualBus((1, 2, 3), fault_rate=0.3, seed=9)
    drv = Driver(Recorder(Bus(VirtualStream(vbus), timeout_us=500), log), log=lambda *a: None)

    async def main():
        done = []

        async def other():
            while not done:
                log.append("o")
                await asyncio.sleep(0)

        t = asyncio.create_task(other())
        await asyncio.sleep(0)
        await drv.scan(1, 30)
        for sid in (1, 2, 3, 9):
            for op in (drv.ping(sid), drv.state(sid), drv.set_mode(sid, 0)):
                try:
                    await op
                except CommandError:
                    pass
        vbus.fault_rate = 0
        await drv.set_id(3, 30)
        await drv.sync_state([1, 2, 30])
        done.append(1)
        await t

    asyncio.run(main())
    seq = "".join(log)
    assert seq.count("T") > 80 and drv.stats["retries"] > 5
    assert "TT" not in seq, seq
