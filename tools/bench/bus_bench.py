# Bus timing: per operation, the wire time at 1 Mbit/s (8N1: 10 us a byte)
# of its request and reply against the driver's own time per transaction on
# the in-process virtual bus (driver and Python bus twin end to end, the
# virtual servos' replies replayed as recorded: a real servo answers on its
# own CPU), on CPython and under the MicroPython VM; and the cycle rate of a
# 16-servo sync-read telemetry loop on the host (live virtual servos).
import asyncio
import os
import sys

import codec_bench
from cases import bus_times
from common import ROOT, Row

sys.path.insert(0, os.path.join(ROOT, "lib"))
sys.path.insert(0, os.path.join(ROOT, "tools"))

from esp32motor.st3215 import api as p  # noqa: E402
from esp32motor.st3215.bus import Bus  # noqa: E402
from esp32motor.st3215.driver import Driver  # noqa: E402
from simulator.stbus_model import VirtualBus, VirtualStream  # noqa: E402

SECTION = "bus"
US_PER_BYTE = 10.0
notes = []


def _rows(res, where, loop=True):
    us = 1e6
    rows = []
    for label, ntx, nrx, t in res["ops"]:
        wire = (ntx + nrx) * US_PER_BYTE
        rows.append(Row(SECTION, "%s: driver us/txn, %s" % (label, where), t * us, "us",
                        "wire %d+%d B" % (ntx, nrx), wire))
    if loop:
        wire = (ntx + nrx) * US_PER_BYTE  # the last op: the 16-servo sync read
        rows.append(Row(SECTION, "16-servo telemetry loop, %s" % where, 1 / res["loop"], "Hz", "wire limit", us / wire))
    return rows


async def _scan_stall(timeout_us, to=253):
    # The longest the event loop went without running an always-ready ticker while the
    # driver scanned 1..to on the virtual bus (servos 1-3; every other id a
    # full timeout, twice with the retry): the bus waits in slices, so this
    # stays near a slice, not a timeout.
    drv = Driver(Bus(VirtualStream(VirtualBus((1, 2, 3))), timeout_us=timeout_us), log=lambda *a: None)
    gaps = []
    done = []

    async def ticker():
        loop = asyncio.get_running_loop()
        last = loop.time()
        while not done:
            await asyncio.sleep(0)  # runs again right after every other task's step
            now = loop.time()
            gaps.append(now - last)
            last = now

    t = asyncio.create_task(ticker())
    await asyncio.sleep(0.01)
    found = await drv.scan(1, to)
    done.append(1)
    await t
    assert found == [1, 2, 3], found
    gaps.sort()
    return gaps[-1] * 1000, gaps[int(len(gaps) * 0.99)] * 1000, drv.scan_ms


def run(quick=False, seconds=0.5):
    if quick:
        seconds = 0.02
    rows = _rows(asyncio.run(bus_times(p, Driver, Bus, VirtualBus, VirtualStream, seconds)), "CPython")
    to = 20 if quick else 253
    stall, p99, took = asyncio.run(_scan_stall(3000, to))
    rows.append(Row(SECTION, "worst event-loop stall, scan 1-%d (3 ms timeout), CPython" % to,
                    stall, "ms", "one bus timeout", 3.0))
    rows.append(Row(SECTION, "p99 event-loop stall, scan 1-%d (3 ms timeout), CPython" % to,
                    p99, "ms", "one bus timeout", 3.0))
    notes.append("bus: the scan took %d ms with an always-ready ticker running; the bus waits in slices of at most"
                 " 2 ms, so a stall beyond that is the host descheduling the process (load average %.1f)"
                 % (took, os.getloadavg()[0]))
    try:
        _, mpy = codec_bench.vm_rates(seconds)
    except RuntimeError as e:
        notes.append("bus: no MicroPython VM rows (%s)" % e)
        return rows
    notes.append("bus: in the MicroPython VM the driver's asyncio.sleep(0) does not yield (the VM yields"
                 " through JavaScript timers, a board in microseconds), hence no VM telemetry loop rate")
    return rows + _rows(mpy, "MicroPython VM", loop=False)
