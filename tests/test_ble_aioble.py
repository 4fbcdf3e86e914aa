# The board's aioble binding under CPython, over stand-ins for aioble and
# bluetooth (tests/support/fakes) written to their real APIs: registration, buffer
# sizes, advertising payloads, writes, notifications and the disconnect path.
import asyncio
import os
import sys

import pytest

from esp32motor import ble as service
from esp32motor.app import App
from simulator.board import Clock, SimBoard
from helpers import tempdir

FAKES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "support", "fakes")


@pytest.fixture
def stack():
    sys.path.insert(0, FAKES)
    for m in ("aioble", "bluetooth", "esp32motor.ble.aioble_binding"):
        sys.modules.pop(m, None)
    import aioble
    import bluetooth

    yield aioble, bluetooth.BLE()
    aioble._reset()
    sys.path.remove(FAKES)
    for m in ("aioble", "bluetooth", "esp32motor.ble.aioble_binding"):
        sys.modules.pop(m, None)


class AiobleBoard(SimBoard):
    # The simulated board with the device's BLE binding: the body of
    # hw.device.Board.ble (the ble face hands in the aioble binding).
    def ble(self, binding):
        import bluetooth

        return binding(bluetooth.UUID)


class Rig:
    def __init__(self, motor_mode="four_motor"):
        self.board = AiobleBoard(tempdir(), motor_mode=motor_mode, clock=Clock(), servos=())
        self.logs = []
        self.app = App(self.board, log=lambda *a: self.logs.append(" ".join(str(x) for x in a)))
        self.app.settings.update({"radio_mode": "ble"})

    async def __aenter__(self):
        self.task = asyncio.create_task(self.app.run())
        return self

    async def __aexit__(self, *exc):
        self.app.stop("test")
        await asyncio.wait_for(self.task, 5)
        self.app.shutdown("test")
        assert not [x for x in self.logs if x.startswith("task failed")], self.logs

    async def until(self, pred, timeout=5):
        for _ in range(int(timeout / 0.005)):
            if pred():
                return True
            await asyncio.sleep(0.005)
        return False


def handles(ble):
    # UUID text -> value handle, from what the binding registered
    return dict((u.text, h) for h, u in ble.uuids.items())


def run(coro):
    asyncio.run(asyncio.wait_for(coro, 30))


def test_registration_flags_buffers_and_advertising(stack):
    aioble, ble = stack

    async def main():
        async with Rig() as rig:
            assert await rig.until(lambda: ble.advertising is not None)
            (svc_uuid, chars), = ble.services
            assert svc_uuid == __import__("bluetooth").UUID(service.SERVICE_UUID)
            flags = {"R": 0x02, "W": 0x08, "N": 0x10}
            expect = []
            for key, label, uuid, props, length, buf in service.CHARACTERISTICS:
                expect.append((uuid, sum(flags[p] for p in props)))
            assert [(u.text, f) for u, f in chars] == expect
            h = handles(ble)
            for key, label, uuid, props, length, buf in service.CHARACTERISTICS:
                if "W" in props:
                    assert ble.buffers[h[uuid]] == buf > length  # no valid write is truncated
                if "R" in props:
                    assert ble.values[h[uuid]] == bytes(length)  # zeroed defaults
            assert ble.buffers[h["E3910004-4567-4321-ABCD-ABCDEF012345"]] >= 98
            assert ble.cfg["gap_name"] == "ESP32 Motor"
            interval, adv, resp, connectable = ble.advertising
            assert (adv, resp, connectable) == (service.adv_payload(), service.scan_response(), True)

    run(main())


def test_writes_reads_notify_and_disconnect(stack):
    aioble, ble = stack
    MOTORS = "E3910003-4567-4321-ABCD-ABCDEF012345"
    WIFI = "E3910004-4567-4321-ABCD-ABCDEF012345"

    async def main():
        async with Rig() as rig:
            assert await rig.until(lambda: ble.advertising is not None)
            h = handles(ble)
            ble.central_connect()
            assert await rig.until(lambda: any(x.startswith("ble: connected") for x in rig.logs))
            ble.central_subscribe(h[MOTORS])
            ble.central_write(h[MOTORS], bytes([10, 246, 0, 100]))
            assert await rig.until(lambda: rig.app.state.motors == [10, -10, 0, 100])
            assert ble.central_read(h[MOTORS]) == bytes([10, 246, 0, 100])
            assert ble.notifications[-1] == (h[MOTORS], bytes([10, 246, 0, 100]))
            assert "ble: write Motors handle 0x%04x len 4: 0a f6 00 64" % h[MOTORS] in rig.logs
            # another interface: the value and a notification follow
            rig.app.commands.set_all_motors(5)
            assert ble.central_read(h[MOTORS]) == bytes([5, 5, 5, 5])
            assert ble.notifications[-1] == (h[MOTORS], bytes([5, 5, 5, 5]))
            # a rejected write changes nothing; its bytes stay only in the buffer
            ble.central_write(h[MOTORS], bytes([101, 0, 0, 0]))
            assert await rig.until(lambda: "Motors write rejected" in rig.logs[-1])
            assert rig.app.state.motors == [5, 5, 5, 5]
            # writes arrive in order with their own bytes (capture)
            ble.central_write(h[MOTORS], bytes([1, 1, 1, 1]))
            ble.central_write(h[MOTORS], bytes([2, 2, 2, 2]))
            assert await rig.until(lambda: rig.app.state.motors == [2, 2, 2, 2])
            assert [x[-11:] for x in rig.logs if x.startswith("ble: write Motors")][-2:] == ["01 01 01 01", "02 02 02 02"]
            # the longest WiFi Config fits; a longer one arrives long and is rejected
            ble.central_write(h[WIFI], b"S" * 32 + b"\x00" + b"p" * 64)
            assert await rig.until(lambda: rig.app.settings.get("wifi_password") == "p" * 64)
            ble.central_write(h[WIFI], b"S" * 32 + b"\x00" + b"q" * 70)
            assert await rig.until(lambda: "WiFi Config write rejected" in rig.logs[-1])
            assert rig.app.settings.get("wifi_password") == "p" * 64
            assert "qqqq" not in "\n".join(rig.logs) and "pppp" not in "\n".join(rig.logs)
            # disconnect: motors stop, advertising restarts, a new central works
            ble.central_disconnect()
            assert await rig.until(lambda: rig.app.state.motors == [0, 0, 0, 0])
            assert await rig.until(lambda: len(ble.adverts) == 2)
            assert ble.adverts[1] == ble.adverts[0]
            ble.central_connect()
            ble.central_write(h[MOTORS], bytes([7, 0, 0, 0]))
            assert await rig.until(lambda: rig.app.state.motors == [7, 0, 0, 0])

    run(main())


def test_stop_while_advertising_ends_cleanly(stack):
    aioble, ble = stack

    async def main():
        async with Rig() as rig:
            assert await rig.until(lambda: ble.advertising is not None)
        assert ble.advertising is None  # advertising stopped with the app
        assert not ble.active()  # and the radio is off

    run(main())
