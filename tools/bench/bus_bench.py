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

from esp32motor.st3215 import protocol as p  # noqa: E402
from esp32motor.st3215.bus import Bus  # noqa: E402
from esp32motor.st3215.driver import Driver  # noqa: E402
from stbus_model import VirtualBus, VirtualStream  # noqa: E402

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


def run(quick=False, seconds=0.5):
    if quick:
        seconds = 0.02
    rows = _rows(asyncio.run(bus_times(p, Driver, Bus, VirtualBus, VirtualStream, seconds)), "CPython")
    try:
        _, mpy = codec_bench.vm_rates(seconds)
    except RuntimeError as e:
        notes.append("bus: no MicroPython VM rows (%s)" % e)
        return rows
    notes.append("bus: in the MicroPython VM the driver's asyncio.sleep(0) does not yield (the VM yields"
                 " through JavaScript timers, a board in microseconds), hence no VM telemetry loop rate")
    return rows + _rows(mpy, "MicroPython VM", loop=False)
