# Smoke test of `make bench` (tools/bench/): each benchmark runs in its tiny
# configuration through the same driver and prints well-formed table rows
# and the machine. Speed is never asserted: benchmarks report, CI does not judge.
# A difference row (the bridge's added latency) may read below zero on a
# noisy host, so its ratio may be negative.
import os
import re
import shutil
import subprocess
import sys

import pytest

# they and the soak compile into build/bench (conftest.py)
pytestmark = pytest.mark.xdist_group("build-bench")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN = os.path.join(ROOT, "tools", "bench", "run.py")
NUM = r"-?\d+(\.\d+)?[kM]?"
ROW = re.compile(r"^\| (?P<section>\w+) +\| (?P<name>.+?) +\| (?P<value>%s)(?: (?P<unit>[\w/]+))? +\| "
                 r"(?P<base_name>.+?) +\| (?P<base>%s|-)(?: [\w/]+)? +\| (?P<ratio>-?\d+\.\d\dx|-) +\| "
                 r"(?P<target>.*?) *\|$" % (NUM, NUM))
HAVE_VM = os.path.isdir(os.path.join(ROOT, "tests", "vm", "node_modules")) and shutil.which("node")

# bench -> (rows it prints, a figure name every run must contain)
EXPECT = {
    "http": (6, "GET /motors req/s"),
    "codec": (4, "parse SYNC_READ, 16 replies"),
    "bus": (6, "16-servo telemetry loop"),
    "bridge": (11, "SDK sync-read 16 servos"),
    "telemetry": (5, "driver CPU per 16-servo cycle, CPython"),
    "heap": (9, "whole app after every feature was used once"),
    "startup": (2, "sim launch -> HTTP on"),
    "mqtt": (2, "set/motor -> PWM p50"),
}


def bench(name):
    out = subprocess.run([sys.executable, RUN, "--only", name, "--quick"], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_bench_prints_well_formed_rows(name):
    if name in ("heap", "startup") and not HAVE_VM:
        pytest.skip("the MicroPython VM is not installed (make node)")
    text = bench(name)
    assert "not measured" not in text, text
    lines = text.splitlines()
    assert lines[0].startswith("| benchmark ")
    rows = [m for m in (ROW.match(line) for line in lines[2:]) if m]
    mine = [m for m in rows if m.group("section") == name]
    count, figure = EXPECT[name]
    assert len(mine) >= count, text
    assert any(figure in m.group("name") for m in mine), text
    for m in mine:
        assert m.group("base_name").strip()
        assert m.group("target") == "" or re.search(r"(>=|<=) .* (met|MISSED)$", m.group("target")), m.group(0)
    for label in ("CPU:", "Python:", "Node:"):
        assert any(line.startswith(label) for line in lines), text
    if name == "heap":  # issue 15's budget: each row printed with its target
        for figure, target in (("whole app after boot (incl. microdot), .mpy in RAM", "<= 64 KiB"),
                               ("whole app after every feature was used once, .mpy in RAM", "<= 80 KiB"),
                               ("whole app after boot, frozen image", "<= 40 KiB")):
            (m,) = [m for m in mine if m.group("name").startswith(figure)]
            assert m.group("target").startswith(target), m.group(0)
        # the ROM filesystem image's row (names in RAM) and the heap at rest
        # after use (the console's everyday parts gone) are information
        for figure in ("whole app after boot, ROM filesystem image", "whole app after every feature, then the console idle"):
            (m,) = [m for m in mine if m.group("name").startswith(figure)]
            assert m.group("target") == "", m.group(0)
        assert "gone once the console was idle" in text and "console.session" in text, text
        assert re.search(r"^heap: frozen image after boot = ROM image - .* stay dynamic", text, re.M), text
        assert any(m.group("name").startswith("  top-level modules (") for m in mine), text  # per subpackage


def test_table_rows_carry_ratio_and_target():
    sys.path.insert(0, os.path.join(ROOT, "tools", "bench"))
    from common import Row, table

    r = Row("x", "fast thing", 900.0, "req/s", "bare", 1000.0).at_least(0.8)
    assert abs(r.ratio - 0.9) < 1e-9 and r.met
    low = Row("x", "heap", 70.0, "", "budget", 28.0).at_most(64.0, "64 KiB")
    assert low.met is False
    lines = table([r, low, Row("x", "no baseline", 1.0, "", "none", None)]).splitlines()
    assert ROW.match(lines[2]).group("target") == ">= 0.8x met"
    assert ROW.match(lines[3]).group("target") == "<= 64 KiB MISSED"
    assert ROW.match(lines[4]).group("ratio") == "-"  # no ratio without a baseline


def test_import_order_puts_dependencies_first():
    # The heap figures are per module only if each module's imports load first.
    sys.path.insert(0, os.path.join(ROOT, "tools", "bench"))
    import vm

    order = vm.import_order()
    assert sorted(order) == sorted(vm.package_sources())
    at = {name: i for i, name in enumerate(order)}
    assert at["esp32motor"] < at["esp32motor.st3215"] < at["esp32motor.st3215.protocol"]
    assert at["esp32motor.compat"] < at["esp32motor.st3215.protocol"] < at["esp32motor.st3215.driver"]
    assert at["esp32motor.errors"] < at["esp32motor.commands"] < at["esp32motor.wiring"]
