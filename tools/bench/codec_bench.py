# Servo codec: packets per second for the same four cases as the C core's
# benchmark program (tools/bench/stbus_core_bench.c), on the Python codec
# (esp32motor.st3215.protocol, here on CPython) and on the C core; ratio C/Python.
import os
import subprocess
import sys
import time

from common import ROOT, Row

sys.path.insert(0, os.path.join(ROOT, "lib"))

from esp32motor.st3215 import protocol as p  # noqa: E402

SECTION = "codec"
N_SERVOS = 16
C_BENCH = os.path.join(ROOT, "build", "c", "stbus_core_bench")
CASES = (
    ("build_ping", "build ping"),
    ("build_move", "build move (WritePosEx)"),
    ("build_sync_write_16", "build SYNC_WRITE, 16 servos"),
    ("parse_sync_read_16", "parse SYNC_READ, 16 replies"),
)


def python_cases():
    # Same work per packet as the C program: fresh targets per sync write,
    # 2-byte (position) replies for the sync read.
    buf = bytearray(p.MAX_PACKET)
    ids = list(range(1, N_SERVOS + 1))
    replies = bytearray(N_SERVOS * 8)
    n = 0
    for k, sid in enumerate(ids):
        n += p.build(memoryview(replies)[n:], sid, 0, bytes((k * 16, 0x08)))
    st = p.Status()

    def ping(i):
        return p.build_ping(buf, 1 + i % 200)

    def move(i):
        return p.build_move(buf, 1, i % 4096 - 2048, 1000, 50)

    def sync_write(i):
        return p.build_sync_move(buf, [(sid, (i + k) % 4096, 1000, 50) for k, sid in enumerate(ids)])

    def sync_read(i):
        return len(p.parse_sync_read(replies, n, ids, 2, st))

    return {"build_ping": ping, "build_move": move, "build_sync_write_16": sync_write,
            "parse_sync_read_16": sync_read}


def rate(fn, seconds):
    count = 0
    batch = 100
    t0 = time.perf_counter()
    while True:
        for k in range(batch):
            fn(count + k)
        count += batch
        t = time.perf_counter() - t0
        if t >= seconds:
            return count / t


def c_rates(exe, seconds):
    if not exe:
        exe = C_BENCH
        subprocess.run(["make", "-s", os.path.relpath(exe, ROOT)], cwd=ROOT, check=True)
    out = subprocess.run([exe, str(seconds)], capture_output=True, text=True, check=True).stdout
    rates = {}
    for line in out.splitlines():
        name, value = line.split()
        rates[name] = float(value)
    return rates


def run(quick=False, c_bench=None, seconds=0.5):
    if quick:
        seconds = 0.02
    py = python_cases()
    c = c_rates(c_bench, seconds)
    rows = []
    for key, label in CASES:
        rows.append(Row(SECTION, label, c[key], "pkt/s", "Python codec", rate(py[key], seconds)).at_least(10))
    return rows
