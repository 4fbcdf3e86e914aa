# Heap under MicroPython (issue 15's budget): the package and microdot
# compiled with the pinned mpy-cross and loaded as .mpy by the MicroPython VM
# (32-bit WebAssembly), as a board deployed with mpremote loads them into RAM;
# and the same tree as a ROM filesystem image (mpremote romfs), whose bytecode
# stays in flash but whose names are interned into RAM. A frozen image keeps
# the names and the module tables in flash too: its figures are the ROM
# image's, less what those cost there, plus the names a frozen build still
# interns (frozen_qstrs.py). Measured after gc.collect(): the whole
# application on the simulated board after boot, then after every feature was
# used once (vm_heap.FEATURES), and each module's import (dependencies first,
# so each figure is the module's own), summed per subpackage. Module lists
# come from the tree (vm.package_sources), so they follow the layout.
import json
import re

import frozen_qstrs
import vm
from common import Row

SECTION = "heap"
KIB = 1024.0
BOOT_BUDGET = 64 * 1024      # whole app after boot, .mpy in RAM
FEATURES_BUDGET = 80 * 1024  # ... after every feature was used once
FROZEN_BUDGET = 40 * 1024    # whole app after boot, frozen image (names and bytecode in flash)
SCRIPT = "vm_heap.py"
notes = []
_QSTR = re.compile(r"qstr pool: n_pool=\d+, n_qstr=(\d+), n_str_data_bytes=(\d+), n_total_bytes=(\d+)")


def _results(lines):
    # -> (the "BENCH" results, {tag: the ROM image files loaded at a qstr
    # dump}, the summary lines of qstr_info() outside the dumps (a dump has
    # its own), the dumps (frozen_qstrs.parse_dumps)).
    res, files, summaries, inside = [], {}, [], False
    for line in lines:
        if line.startswith("QSTRS "):
            inside = line != "QSTRS end"
        elif line.startswith("BENCH "):
            got = json.loads(line[6:])
            if "rom_files" in got:
                files[got["rom_files"]] = got["files"]
            else:
                res.append(got)
        elif not inside and _QSTR.match(line):
            summaries.append(_QSTR.match(line))
    return res, files, summaries, frozen_qstrs.parse_dumps(lines)


def per_module(modules, libs, rom=False, dump=()):
    # -> [{"module", "bytes", "raw"} | {"module", "skipped"}], the qstr
    # table's growth spread evenly over the qstrs each module added ("raw":
    # as measured); with `dump` (ROM image), each module named there also gets
    # "frozen" (its figure in a frozen build, frozen_qstrs.phase).
    lines = vm.lines(SCRIPT, {"mode": "modules", "modules": modules, "rom": rom, "qstrs": bool(dump),
                              "dump": list(dump)}, libs)
    res, files, summaries, dumps = _results(lines)
    qs = []
    for m in summaries:
        n, data, total = (int(x) for x in m.groups())
        qs.append((n, total - data))
    if len(qs) != len(res) + 1:
        raise RuntimeError("VM printed %d qstr lines for %d modules" % (len(qs), len(res)))
    added = [qs[i + 1][0] - qs[i][0] for i in range(len(res))]
    table = [qs[i + 1][1] - qs[i][1] for i in range(len(res))]
    per_qstr = float(sum(table)) / max(1, sum(added))
    for r, n, t in zip(res, added, table):
        if "bytes" in r:
            r["raw"] = r["bytes"]
            r["bytes"] = int(round(r["bytes"] - t + n * per_qstr))
            if r["module"] in dump:
                tags = ("before " + r["module"], "after " + r["module"])
                p = frozen_qstrs.phase(dumps[tags[0]], dumps[tags[1]], files[tags[0]], files[tags[1]],
                                       *_frozen_set(libs))
                r["frozen"] = frozen_qstrs.frozen_figure(r["raw"], p)
    return res


_FROZEN = {}


def _frozen_set(libs):
    # (the .mpy files the manifest freezes, the names a frozen build holds in
    # flash): the compiled tree the ROM image was made of.
    lib = libs[0][:-len(".romfs")]
    if lib not in _FROZEN:
        mpys = frozen_qstrs.tree_mpys(lib)
        _FROZEN[lib] = (mpys, frozen_qstrs.frozen_names(mpys))
    return _FROZEN[lib]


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


def unix_app(lib, rom=None):
    # The whole app under the MicroPython unix port (64-bit), from the same
    # .mpy tree (or ROM image), serving real requests over loopback
    # (tools/bench/unix_heap.py).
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
        r = subprocess.run(micropython_command() + [os.path.join(HERE, "unix_heap.py"), str(free_port()), state]
                           + ([rom] if rom else []),
                           env=env, capture_output=True, text=True, timeout=120)
    for line in r.stdout.splitlines():
        if line.startswith("BENCH "):
            got = json.loads(line[6:])
            if got.get("failure"):
                raise RuntimeError("the app failed on the unix port: %s" % got["failure"])
            return got
    raise RuntimeError("the unix port printed no result:\n" + r.stdout + r.stderr)


def _app(libs, run_ms, rom=False, idle=False, driving=False):
    # The whole app's figures, without the modules imported before it (_pre).
    # A ROM image run adds "phases": {"boot"|"features": frozen_qstrs.phase}.
    res, files, summaries, dumps = _results(
        vm.lines(SCRIPT, {"mode": "app", "run_ms": run_ms, "features": True, "rom": rom, "qstrs": rom,
                                   "idle": idle, "driving": driving}, libs))
    app = res[0]
    if app.get("failure") or app.get("app") is None or app.get("features") is None:
        raise RuntimeError("the app failed in the VM: %s" % app.get("failure"))
    if app.get("wrong"):
        notes.append("heap: features answered other than expected%s: %s"
                      % (" (ROM image)" if rom else "", "; ".join(app["wrong"])))
    if app.get("wrong_driving"):
        notes.append("heap: driving answered other than expected: %s" % "; ".join(app["wrong_driving"]))
    if rom:
        app["phases"] = {k: frozen_qstrs.phase(dumps["before"], dumps[k], files["before"], files[k],
                                               *_frozen_set(libs)) for k in ("boot", "features")}
        # each sample printed the table's summary: the figures subtract the
        # phase's last dump, so say if the table grew while sampling
        grew = sorted({int(m.group(1)) for m in summaries} - {dumps[k]["n_qstr"] for k in ("boot", "features")})
        if grew:
            notes.append("heap: the qstr table grew while sampling (%s names before the phase's last dump): "
                         "the frozen-image figures are a little low" % ", ".join(map(str, grew)))
    return app


def _pre(app, per):
    # The package modules the simulated board imported before the app (the
    # board interface, which a board's own Board loads too) are added with
    # their import figure from `per`.
    pre = sum(r.get("bytes", 0) for r in per if r["module"] in app["preloaded"])
    for k in ("app", "low", "high", "driving", "features", "features_low", "features_high", "idle"):
        if k in app:
            app[k] += pre


def run(quick=False):
    lib = vm.compile_tree("mpy")
    run_ms = 300 if quick else 3000
    per = per_module(list(vm.MICRODOT_MODULES) + vm.import_order(), [lib])
    app = _app([lib], run_ms, idle=True, driving=True)
    _pre(app, per)
    bare = vm.run(SCRIPT, {"mode": "bare"}, [lib])[0]["bare"]
    rom = rom_image(lib)
    rom_app = _app([rom], run_ms, rom=True)
    rom_per = per_module(vm.import_order(), [rom], rom=True, dump=rom_app["preloaded"])
    phases = rom_app["phases"]
    frozen = {k: frozen_qstrs.frozen_figure(rom_app["app" if k == "boot" else k], phases[k])
              + sum(r["frozen"] for r in rom_per if r["module"] in rom_app["preloaded"])
              for k in ("boot", "features")}
    _pre(rom_app, rom_per)
    rows = [
        Row(SECTION, "whole app after boot (incl. microdot), .mpy in RAM, KiB", app["app"] / KIB, "",
            "bare microdot app", bare / KIB).at_most(BOOT_BUDGET / KIB, "64 KiB"),
        Row(SECTION, "whole app after driving over HTTP (motors, servos, state), .mpy in RAM, KiB",
            app["driving"] / KIB, "", "after boot", app["app"] / KIB),
        Row(SECTION, "whole app after every feature was used once, .mpy in RAM, KiB", app["features"] / KIB, "",
            "after boot", app["app"] / KIB).at_most(FEATURES_BUDGET / KIB, "80 KiB"),
        Row(SECTION, "whole app after every feature, then the console idle, .mpy in RAM, KiB", app["idle"] / KIB,
            "", "after every feature", app["features"] / KIB),
        Row(SECTION, "whole app after boot, frozen image (qstrs and bytecode in flash), KiB", frozen["boot"] / KIB,
            "", "ROM filesystem image", rom_app["app"] / KIB).at_most(FROZEN_BUDGET / KIB, "40 KiB"),
        Row(SECTION, "whole app after every feature, frozen image (qstrs and bytecode in flash), KiB",
            frozen["features"] / KIB, "", "ROM filesystem image", rom_app["features"] / KIB),
        Row(SECTION, "whole app after boot, ROM filesystem image (mpremote romfs), qstrs in RAM, KiB",
            rom_app["app"] / KIB, "", ".mpy in RAM", app["app"] / KIB),
        Row(SECTION, "whole app after every feature, ROM filesystem image (mpremote romfs), qstrs in RAM, KiB",
            rom_app["features"] / KIB, "", ".mpy in RAM", app["features"] / KIB),
    ]
    _frozen_notes(phases, rom_per, rom_app["preloaded"])
    mods = [r for r in per if "bytes" in r and r["module"].startswith(vm.PACKAGE)]
    md = sum(r["bytes"] for r in per if "bytes" in r and not r["module"].startswith(vm.PACKAGE))
    pkg = sum(r["bytes"] for r in mods)
    skipped = [r["module"] for r in per if "skipped" in r]
    rows.append(Row(SECTION, "%s imported, every module (%d), the old package sum, KiB" % (vm.PACKAGE, len(mods)),
                    pkg / KIB, "", "microdot imported", md / KIB))
    for what, loaded in (("after boot", app["loaded"]), ("after every feature", app["features_loaded"])):
        got = [r for r in mods if r["module"] in loaded]
        rows.append(Row(SECTION, "  of which loaded %s (%d modules), KiB" % (what, len(got)),
                        sum(r["bytes"] for r in got) / KIB, "", "whole app " + what,
                        (app["app"] if what == "after boot" else app["features"]) / KIB))
    groups = {}
    for r in mods:
        groups.setdefault(vm.subpackage(r["module"]) or "", []).append(r)
    for name in sorted(groups, key=lambda g: -sum(r["bytes"] for r in groups[g])):
        got = groups[name]
        label = "%s/" % name if name else "top-level modules"
        at_boot = sum(1 for r in got if r["module"] in app["loaded"])
        rows.append(Row(SECTION, "  %s (%d modules, %d at boot), KiB" % (label, len(got), at_boot),
                        sum(r["bytes"] for r in got) / KIB, "", "share of package", pkg / KIB))
    pre = app["preloaded"]
    if pre:
        notes.append("heap: imported by the simulated board before the app, added with their import figure: %s"
                     % ", ".join(pre))
    left = sorted(set(app["features_loaded"]) - set(app["idle_loaded"]))
    notes.append("heap: gone once the console was idle (the everyday parts it lets go, loaded again by the next "
                 "byte): %s" % (", ".join(m[len(vm.PACKAGE) + 1:] for m in left) or "none"))
    released = sorted(set(app.get("released", ())) - set(app["features_loaded"]))
    never = sorted(set(vm.package_sources()) - set(app["features_loaded"]) - set(released))
    notes.append("heap: loaded by a feature and released after its call (cold parts, not in the figure after every "
                 "feature): %s" % ", ".join(m[len(vm.PACKAGE) + 1:] for m in released))
    notes.append("heap: not loaded by any feature used (hardware, BLE, MQTT, the bridge, an update's receiver, "
                 "boot paths): %s" % ", ".join(m[len(vm.PACKAGE) + 1:] or m for m in never))
    unix = unix_app(lib)
    rows.append(Row(SECTION, "whole app after boot, unix port (64-bit), KiB", unix["app"] / KIB, "",
                    "the VM (32-bit)", app["app"] / KIB))
    notes.append("heap: unix port = median of 9 samples after boot and 2 requests over loopback, %.1f-%.1f KiB "
                 "(a 64-bit heap of %d KiB: pointers twice a board's)" % (unix["low"] / KIB, unix["high"] / KIB,
                                                                         unix["heap"] // 1024))
    rom_mods = [r for r in rom_per if "bytes" in r]
    rows.append(Row(SECTION, "%s imported, every module, ROM filesystem image, KiB" % vm.PACKAGE,
                    sum(r["bytes"] for r in rom_mods) / KIB, "", "loaded into RAM", pkg / KIB))
    for r in vm.run(SCRIPT, {"mode": "upload", "kib": 64 if quick else 256}, [lib]):
        rows.append(Row(SECTION, "OTA %s upload, peak heap above the app, KiB" % r["kind"], r["peak"] / KIB, "",
                        "upload size", r["kib"]))
    if skipped:
        notes.append("heap: not loadable in the VM (hardware or aioble): %s" % ", ".join(skipped))
    notes.append("heap: the app ran %d ms with its tasks after boot and again after the %d features (HTTP "
                 "requests, console lines, a WebSocket); each figure = median of samples every 100 ms, after boot "
                 "%.1f-%.1f KiB, after the features %.1f-%.1f KiB"
                 % (run_ms, app["n_features"], app["low"] / KIB, app["high"] / KIB,
                    app["features_low"] / KIB, app["features_high"] / KIB))
    return rows



def _frozen_notes(phases, rom_per, preloaded):
    # How the frozen-image rows came from the ROM image's (frozen_qstrs.py),
    # with what stays dynamic, so a reader can check it.
    import os

    from common import ROOT

    simulated = frozen_qstrs.source_names(os.path.join(ROOT, "tools", "simulator"), "simulator",
                                          "/proj/tools/simulator/")
    for k, what in (("boot", "after boot"), ("features", "after every feature")):
        p = phases[k]
        stay = p["stay"]
        kinds = frozen_qstrs.kinds(stay, simulated)
        notes.append("heap: frozen image %s = ROM image - %.1f KiB of names it interned into RAM - %.1f KiB of "
                     "module tables and constants (flash when frozen) + %.1f KiB for the names a frozen build "
                     "still interns: of the %d names the app interned, %d are in the frozen modules' qstr "
                     "tables (flash), %d stay dynamic: %s"
                     % (what, p["romfs_names"] / KIB, p["held"] / KIB, p["frozen_names"] / KIB, p["new"],
                        p["new"] - len(stay), len(stay),
                        "; ".join("%d %s (e.g. %s)" % (len(v), name, ", ".join(repr(q) for q in v[:4]))
                                  for name, v in kinds.items() if v)))
    for r in rom_per:
        if r["module"] in preloaded:
            notes.append("heap: %s (imported before the app) adds %.2f KiB to the ROM image rows, %.2f KiB to "
                         "the frozen ones" % (r["module"], r["bytes"] / KIB, r["frozen"] / KIB))
