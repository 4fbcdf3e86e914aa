# Bus timing: per operation, the wire time at 1 Mbit/s (8N1: 10 us a byte)
# of its request and reply against the driver's own time per transaction on
# the in-process virtual bus (end to end, minus the time the virtual servos
# spend answering, which a real servo spends on its own CPU); and the cycle
# rate of a 16-servo sync-read telemetry loop on the host.
import asyncio
import os
import sys
import time

from common import ROOT, Row

sys.path.insert(0, os.path.join(ROOT, "lib"))
sys.path.insert(0, os.path.join(ROOT, "tools"))

from esp32motor.st3215 import protocol as p  # noqa: E402
from esp32motor.st3215.bus import Bus  # noqa: E402
from esp32motor.st3215.driver import Driver  # noqa: E402
from stbus_model import VirtualBus, VirtualStream  # noqa: E402

SECTION = "bus"
US_PER_BYTE = 10.0
N_SERVOS = 16
_STATE = 15  # the driver's state block: 15 bytes from address 56


class TimedStream(VirtualStream):
    # Accounts the time the virtual servos take to answer (their model).
    model_s = 0.0

    def write(self, buf):
        t0 = time.perf_counter()
        n = VirtualStream.write(self, buf)
        self.model_s += time.perf_counter() - t0
        return n


def _sizes():
    # (label, request bytes, reply bytes, coroutine factory) per operation.
    b = bytearray(p.MAX_PACKET)
    ids = list(range(1, N_SERVOS + 1))
    moves = [(sid, 2048 + sid, 1000, 50) for sid in ids]
    return [
        ("ping", p.build_ping(b, 1), 6, lambda d, i: d.ping(1)),
        ("read state (15 B)", p.build_read(b, 1, 56, _STATE), 6 + _STATE, lambda d, i: d.state(1)),
        ("move with ack", p.build_move(b, 1, 2048, 1000, 50), 6, lambda d, i: d.move(1, 1000 + i % 2000, 1000, 50)),
        ("sync move, 16 servos", p.build_sync_move(b, moves), 0, lambda d, i: d.move_many(moves)),
        ("sync read state, 16", p.build_sync_read(b, 56, _STATE, ids), N_SERVOS * (6 + _STATE),
         lambda d, i: d.sync_state(ids)),
    ]


async def _time_op(drv, stream, op, seconds):
    # -> (seconds per call end to end, of which in the servo model)
    n = 0
    stream.model_s = 0.0
    t0 = time.perf_counter()
    while True:
        for _ in range(10):
            await op(drv, n)
            n += 1
        t = time.perf_counter() - t0
        if t >= seconds:
            return t / n, stream.model_s / n


async def _run(seconds):
    vbus = VirtualBus(range(1, N_SERVOS + 1))
    stream = TimedStream(vbus)
    drv = Driver(Bus(stream), log=lambda *a: None)
    out = []
    for label, ntx, nrx, op in _sizes():
        e2e, model = await _time_op(drv, stream, op, seconds)
        out.append((label, ntx, nrx, e2e, model))
    if drv.stats["timeouts"] or drv.stats["bad_replies"]:
        raise RuntimeError("virtual bus errors: %r" % drv.stats)
    return out


def run(quick=False, seconds=0.5):
    if quick:
        seconds = 0.02
    us = 1e6
    rows = []
    for label, ntx, nrx, e2e, model in asyncio.run(_run(seconds)):
        wire = (ntx + nrx) * US_PER_BYTE
        rows.append(Row(SECTION, "%s: driver us/txn" % label, (e2e - model) * us, "us",
                        "wire %d+%d B" % (ntx, nrx), wire))
        if label.startswith("sync read"):
            cycle = Row(SECTION, "16-servo telemetry loop", 1 / e2e, "Hz", "wire limit", us / wire)
    rows.append(cycle)
    return rows
