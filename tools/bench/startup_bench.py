# Start-up: launch of tools/sim.py to its "HTTP on" line against the bare
# microdot app started the same way; and the device-side import time of the
# package under the MicroPython VM, from .mpy against compiling the sources.
import inspect
import os
import shutil
import sys
import tempfile

import vm
from common import ROOT, Row, bare_server, free_port, sim_server

sys.path[:0] = [os.path.join(ROOT, "lib"), os.path.join(ROOT, "tools")]

from simulator.board import SimWLAN  # noqa: E402

SECTION = "startup"
notes = []


def _launch(quick):
    # Best of a few launches: the floor is what start-up costs, the rest noise.
    sim, bare = [], []
    for _ in range(1 if quick else 3):
        state = tempfile.mkdtemp(prefix="bench-sim-")
        try:
            with sim_server(state, free_port()) as s:
                sim.append(s.started_s)
            with bare_server(free_port()) as b:
                bare.append(b.started_s)
        finally:
            shutil.rmtree(state, ignore_errors=True)
    return min(sim), min(bare)


def _import_ms(kind, quick):
    # Package modules in dependency order; microdot loads first, untimed.
    lib = vm.compile_tree(kind)
    best = None
    for _ in range(1 if quick else 3):
        r = vm.run("vm_heap.py", {"mode": "import_time", "untimed": list(vm.MICRODOT_MODULES),
                                  "modules": vm.import_order()}, [lib])[0]
        ms = r["import_us"] / 1000.0
        best = ms if best is None else min(best, ms)
    return best, r["modules"]


def run(quick=False):
    sim, bare = _launch(quick)
    rows = [Row(SECTION, "sim launch -> HTTP on", sim * 1000, "ms", "bare microdot app", bare * 1000)]
    vm.check_node()
    mpy, n = _import_ms("mpy", quick)
    py, _ = _import_ms("py", quick)
    rows.append(Row(SECTION, "VM: import %s (%d modules, .mpy)" % (vm.PACKAGE, n), mpy, "ms",
                    "same from .py sources", py))
    wifi_ms = inspect.signature(SimWLAN).parameters["connect_ms"].default
    notes.append("startup: the sim's figure includes the %d ms its simulated station takes to get an IP" % wifi_ms)
    return rows
