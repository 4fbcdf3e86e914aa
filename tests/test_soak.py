# The short soak (tools/bench/soak.py --short): the whole application on the
# simulated board in the MicroPython VM at the board's 56 KiB starting heap,
# a few thousand mixed operations (HTTP incl. refusals and the page, the
# WebSocket at 50 Hz, console lines, BLE GATT writes and reads, telemetry of
# 16 servos, settings changes, a reboot). A functional check: it fails on a
# MemoryError or any fault, or an answer that is not the expected one; never
# on a time or the heap's peak (`make soak` reports those and the leak).
import os
import subprocess
import sys

import pytest

# it and the benchmarks compile into build/bench (conftest.py)
pytestmark = pytest.mark.xdist_group("build-bench")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_short_soak_has_no_fault_and_no_leak():
    if not os.path.isdir(os.path.join(ROOT, "tests", "vm", "node_modules")):
        pytest.skip("the MicroPython VM is not installed (make node)")
    out = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "bench", "soak.py"), "--short"],
                         capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "soak: passed" in out.stdout
    assert "operations in" in out.stdout
