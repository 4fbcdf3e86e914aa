# Servo codec: packets per second for the same four cases as the C core's
# benchmark program (tools/bench/stbus_core_bench.c), on the Python codec
# (esp32motor.st3215.protocol) under CPython and under the MicroPython VM,
# and on the C core; ratio C/Python.
import os
import subprocess
import sys

import vm
from cases import codec_cases, rate
from common import ROOT, Row

sys.path.insert(0, os.path.join(ROOT, "lib"))

from esp32motor.st3215 import api as p  # noqa: E402

SECTION = "codec"
C_BENCH = os.path.join(ROOT, "build", "c", "stbus_core_bench")
CASES = (
    ("build_ping", "build ping"),
    ("build_move", "build move (WritePosEx)"),
    ("build_sync_write_16", "build SYNC_WRITE, 16 servos"),
    ("parse_sync_read_16", "parse SYNC_READ, 16 replies"),
)
notes = []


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


def vm_rates(seconds, _done={}):
    # (codec rates, bus times) of the same cases under the MicroPython VM;
    # one VM run serves this benchmark and bus_bench.
    if seconds not in _done:
        _done[seconds] = vm.run("vm_speed.py", {"seconds": seconds}, [vm.compile_tree("mpy")])[0]
    r = _done[seconds]
    return r["codec"], r["bus"]


def run(quick=False, c_bench=None, seconds=0.5):
    # C and Python alternate, best of three each: the machine's load only
    # ever slows a run down.
    if quick:
        seconds = 0.02
    py = codec_cases(p)
    c, cpy = {}, {}
    for _ in range(1 if quick else 3):
        for key, value in c_rates(c_bench, seconds / 3).items():
            c[key] = max(c.get(key, 0.0), value)
        for key in py:
            cpy[key] = max(cpy.get(key, 0.0), rate(py[key], seconds / 3, 1))
    rows = []
    for key, label in CASES:
        rows.append(Row(SECTION, label, c[key], "pkt/s", "Python codec, CPython", cpy[key]).at_least(10))
    try:
        mpy, _ = vm_rates(seconds)
    except RuntimeError as e:
        notes.append("codec: no MicroPython VM rows (%s)" % e)
        return rows
    for key, label in CASES:
        rows.append(Row(SECTION, label, c[key], "pkt/s", "Python codec, MicroPython VM", mpy[key]).at_least(10))
    return rows
