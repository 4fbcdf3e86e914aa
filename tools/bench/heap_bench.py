# Heap under MicroPython: the package and microdot compiled with the pinned
# mpy-cross and loaded as .mpy by the MicroPython VM (32-bit WebAssembly), as
# a board deployed with mpremote loads them into RAM. Measured after
# gc.collect(): each module's import (dependencies first, so each figure is
# the module's own), and the whole application started on the simulated board.
import json
import re

import vm
from common import Row

SECTION = "heap"
KIB = 1024.0
APP_BUDGET = 64 * 1024
PACKAGE_BUDGET = 32 * 1024
SCRIPT = "vm_heap.py"
notes = []
_QSTR = re.compile(r"qstr pool: n_pool=\d+, n_qstr=(\d+), n_str_data_bytes=(\d+), n_total_bytes=(\d+)")


def per_module(modules, libs, rom=False):
    # -> [{"module", "bytes"} | {"module", "skipped"}], the qstr table's growth
    # spread evenly over the qstrs each module added.
    res, qs = [], []
    for line in vm.lines(SCRIPT, {"mode": "modules", "modules": modules, "rom": rom}, libs):
        m = _QSTR.match(line)
        if m:
            n, data, total = (int(x) for x in m.groups())
            qs.append((n, total - data))
        elif line.startswith("BENCH "):
            res.append(json.loads(line[6:]))
    if len(qs) != len(res) + 1:
        raise RuntimeError("VM printed %d qstr lines for %d modules" % (len(qs), len(res)))
    added = [qs[i + 1][0] - qs[i][0] for i in range(len(res))]
    table = [qs[i + 1][1] - qs[i][1] for i in range(len(res))]
    per_qstr = float(sum(table)) / max(1, sum(added))
    for r, n, t in zip(res, added, table):
        if "bytes" in r:
            r["bytes"] = int(round(r["bytes"] - t + n * per_qstr))
    return res


def rom_image(lib):
    # build/bench/app.romfs: the compiled tree as a ROM filesystem image,
    # made by mpremote's own builder.
    import contextlib
    import io

    from mpremote.romfs import make_romfs

    with contextlib.redirect_stdout(io.StringIO()):
        image = make_romfs(lib, mpy_cross=False)
    path = lib.rstrip("/") + ".romfs"
    with open(path, "wb") as f:
        f.write(image)
    return path


def unix_app(lib):
    # The whole app under the MicroPython unix port (64-bit), from the same
    # .mpy tree, serving real requests over loopback (tools/bench/unix_heap.py).
    import os
    import subprocess
    import sys
    import tempfile

    from common import HERE, ROOT, free_port

    sys.path.insert(0, os.path.join(ROOT, "tools"))
    from simulator.unix import micropython_command

    tools = os.path.join(ROOT, "tools")
    env = dict(os.environ, MICROPYPATH=":".join([".frozen", lib, tools]))
    with tempfile.TemporaryDirectory(prefix="bench-unix-") as state:
        r = subprocess.run(micropython_command() + [os.path.join(HERE, "unix_heap.py"), str(free_port()), state],
                           env=env, capture_output=True, text=True, timeout=120)
    for line in r.stdout.splitlines():
        if line.startswith("BENCH "):
            got = json.loads(line[6:])
            if got.get("failure"):
                raise RuntimeError("the app failed on the unix port: %s" % got["failure"])
            return got
    raise RuntimeError("the unix port printed no result:\n" + r.stdout + r.stderr)


def run(quick=False):
    lib = vm.compile_tree("mpy")
    per = per_module(list(vm.MICRODOT_MODULES) + vm.import_order(), [lib])
    run_ms = 300 if quick else 3000
    app = vm.run(SCRIPT, {"mode": "app", "run_ms": run_ms}, [lib])[0]
    bare = vm.run(SCRIPT, {"mode": "bare"}, [lib])[0]["bare"]
    if app.get("failure") or app.get("app") is None:
        raise RuntimeError("the app failed in the VM: %s" % app.get("failure"))
    mods = [r for r in per if "bytes" in r and r["module"].startswith(vm.PACKAGE)]
    md = sum(r["bytes"] for r in per if "bytes" in r and not r["module"].startswith(vm.PACKAGE))
    pkg = sum(r["bytes"] for r in mods)
    skipped = [r["module"] for r in per if "skipped" in r]
    rows = [
        Row(SECTION, "whole app running (incl. microdot), KiB", app["app"] / KIB, "",
            "bare microdot app", bare / KIB).at_most(APP_BUDGET / KIB, "64 KiB"),
        Row(SECTION, "%s imported (%d modules), KiB" % (vm.PACKAGE, len(mods)), pkg / KIB, "",
            "microdot imported", md / KIB).at_most(PACKAGE_BUDGET / KIB, "32 KiB"),
    ]
    loaded = [r for r in mods if r["module"] in app.get("loaded", ())]
    rows.append(Row(SECTION, "  of which the running app loads (%d modules), KiB" % len(loaded),
                    sum(r["bytes"] for r in loaded) / KIB, "", "whole app running", app["app"] / KIB))
    for r in sorted(mods, key=lambda r: -r["bytes"])[:5]:
        rows.append(Row(SECTION, "  %s, KiB" % r["module"], r["bytes"] / KIB, "", "share of package", pkg / KIB))
    unix = unix_app(lib)
    rows.append(Row(SECTION, "whole app after boot, unix port (64-bit), KiB", unix["app"] / KIB, "",
                    "the VM (32-bit)", app["app"] / KIB))
    notes.append("heap: unix port = median of 9 samples after boot and 2 requests over loopback, %.1f-%.1f KiB "
                 "(a 64-bit heap of %d KiB: pointers twice a board's)" % (unix["low"] / KIB, unix["high"] / KIB,
                                                                         unix["heap"] // 1024))
    rom = rom_image(lib)
    rom_app = vm.run(SCRIPT, {"mode": "app", "run_ms": run_ms, "rom": True}, [rom])[0]
    rom_mods = [r for r in per_module(vm.import_order(), [rom], rom=True) if "bytes" in r]
    rows.append(Row(SECTION, "whole app running, bytecode in flash (ROM image), KiB", rom_app["app"] / KIB, "",
                    "loaded into RAM", app["app"] / KIB))
    rows.append(Row(SECTION, "%s imported, bytecode in flash, KiB" % vm.PACKAGE,
                    sum(r["bytes"] for r in rom_mods) / KIB, "", "loaded into RAM", pkg / KIB))
    for r in vm.run(SCRIPT, {"mode": "upload", "kib": 64 if quick else 256}, [lib]):
        rows.append(Row(SECTION, "OTA %s upload, peak heap above the app, KiB" % r["kind"], r["peak"] / KIB, "",
                        "upload size", r["kib"]))
    if skipped:
        notes.append("heap: not loadable in the VM (hardware or aioble): %s" % ", ".join(skipped))
    notes.append("heap: the app ran %d ms with its tasks and served %d requests; whole app = median of samples"
                 " every 100 ms, %.1f-%.1f KiB" % (run_ms, len(app["served"]), app["low"] / KIB, app["high"] / KIB))
    return rows
