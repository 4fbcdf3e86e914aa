# The short soak (tools/bench/soak.py --short): the whole application on
# the simulated board, a few thousand mixed operations (HTTP incl. refusals
# and the page, the WebSocket at 50 Hz, console lines, BLE GATT writes and
# reads, telemetry of 16 servos, settings changes, a reboot), in the
# MicroPython VM at the board's 56 KiB starting heap and on the unix port
# under the board's scaled hard cap. A functional check: it fails on a
# MemoryError or any fault, an answer that is not the expected one, or a
# leak (the live heap growing more than 1 KiB over each half of the
# workload, after collecting); never on a time or the heap's figures
# (`make soak` reports and judges those over 20 000 operations).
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
    for where in ("soak (VM", "soak (unix port"):  # both runs, each with the leak's figures
        assert where in out.stdout
    assert out.stdout.count("after the second half") == 2


def _result(**kw):
    # A soak result as soak_app emits it, passing every check.
    r = {"faults": [], "failure": None, "n_unexpected": 0, "unexpected": [], "reboot": "reboot", "boots": 2,
         "after_boot": 98000, "before_reboot": 98100, "after_reboot": 98200, "after": 98300, "leak": 100,
         "live_peak": 120000, "live_peak_phase": "first half", "base": 29000, "runtime": 6000, "first_area": 55552,
         "min_free": 70000, "min_free_phase": "second half", "max_free_block": 9000, "max_free_block_phase": "warm-up",
         "ratio": 1.8, "memory_errors": 0}
    r.update(kw)
    return r


def test_the_soak_fails_on_a_leak_a_memory_error_or_a_missed_budget():
    sys.path.insert(0, os.path.join(ROOT, "tools", "bench"))
    import soak

    assert soak.check(_result(), "VM") == []
    assert soak.check(_result(), "unix") == []
    leak = soak.check(_result(before_reboot=99200, after=99400, leak=1200), "VM", short=True)
    assert len(leak) == 1 and "leak" in leak[0]
    assert any("MemoryError" in x for x in soak.check(_result(memory_errors=2), "unix", short=True))
    assert soak.check(_result(faults=["task failed: MemoryError()"]), "VM", short=True)
    # the VM: the app's live peak (less the harness's share) must fit the board's two areas
    assert soak.check(_result(live_peak=23000 + 111105), "VM") and not soak.check(_result(live_peak=23000 + 111104), "VM")
    assert soak.check(_result(live_peak=200000), "VM", short=True) == []  # --short: no heap budgets
    # the unix port: least free and largest block, scaled back to 32-bit by the ratio
    assert soak.check(_result(min_free=int(16384 * 1.8) - 1), "unix")
    assert soak.check(_result(max_free_block=int(4096 * 1.8) - 32), "unix")
