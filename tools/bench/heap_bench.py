# Heap under MicroPython: the package and microdot compiled with the pinned
# mpy-cross and loaded as .mpy by the MicroPython VM (32-bit WebAssembly), as
# a board deployed with mpremote loads them into RAM. Measured after
# gc.collect(): each module's import (dependencies first, so each figure is
# the module's own), and the whole application started on the simulated board.
import ast
import json
import os
import re
import subprocess

from common import ROOT, Row

SECTION = "heap"
PACKAGE = "esp32motor"
MICRODOT_FILES = ("__init__.py", "microdot.py", "helpers.py", "websocket.py")  # what deploy.py installs
MICRODOT_MODULES = ("microdot", "microdot.helpers", "microdot.websocket")
KIB = 1024.0
APP_BUDGET = 64 * 1024
PACKAGE_BUDGET = 32 * 1024
OUT = os.path.join(ROOT, "build", "bench")
VM_SCRIPT = os.path.join(ROOT, "tools", "bench", "vm_heap.py")
VM_RUNNER = os.path.join(ROOT, "tests", "vm", "heap.mjs")
notes = []


def microdot_dir():
    import microdot

    return os.path.dirname(microdot.__file__)


def _mpy_cross():
    import mpy_cross

    mpy_cross.fix_perms()
    return mpy_cross.mpy_cross


def package_sources():
    # {module name: source path} of every module of the package.
    lib = os.path.join(ROOT, "lib")
    out = {}
    for folder, dirs, names in os.walk(os.path.join(lib, PACKAGE)):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for n in sorted(names):
            if n.endswith(".py"):
                rel = os.path.relpath(os.path.join(folder, n), lib)[:-3].replace(os.sep, ".")
                out[rel[:-9] if rel.endswith(".__init__") else rel] = os.path.join(folder, n)
    return out


def compile_tree(kind="mpy"):
    # build/bench/<kind>/: the package and microdot as .mpy (or as sources).
    dst_root = os.path.join(OUT, kind)
    files = [(src, os.path.relpath(src, os.path.join(ROOT, "lib"))) for src in package_sources().values()]
    md = microdot_dir()
    files += [(os.path.join(md, n), "microdot/" + n) for n in MICRODOT_FILES]
    for src, rel in files:
        dst = os.path.join(dst_root, rel)
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        if kind == "py":
            with open(src, "rb") as f, open(dst, "wb") as g:
                g.write(f.read())
        elif not os.path.exists(dst[:-3] + ".mpy") or os.path.getmtime(dst[:-3] + ".mpy") < os.path.getmtime(src):
            subprocess.run([_mpy_cross(), "-s", rel, "-o", dst[:-3] + ".mpy", src], check=True)
    return dst_root


def _top_level_imports(path, name, is_pkg):
    # Modules a module imports when it is imported (not those inside functions).
    with open(path) as f:
        tree = ast.parse(f.read())
    pkg = name if is_pkg else name.rpartition(".")[0]
    found = []

    def visit(body):
        for node in body:
            if isinstance(node, ast.Import):
                found.extend(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = pkg.split(".")
                    up = parts[: len(parts) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                found.append(base)
                found.extend(base + "." + a.name for a in node.names)  # `from . import x`
            elif isinstance(node, (ast.Try, ast.If)):
                visit(node.body)
                for h in getattr(node, "handlers", []):
                    visit(h.body)
                visit(node.orelse)
                visit(getattr(node, "finalbody", []))

    visit(tree.body)
    return found


def import_order():
    # Package modules, each after what it imports (and after its package).
    src = package_sources()
    deps = {}
    for name, path in src.items():
        is_pkg = path.endswith("__init__.py")
        ds = [d for d in _top_level_imports(path, name, is_pkg) if d in src and d != name]
        if "." in name:
            ds.insert(0, name.rpartition(".")[0])
        deps[name] = ds
    order, seen = [], set()

    def visit(n):
        if n in seen:
            return
        seen.add(n)
        for d in deps[n]:
            visit(d)
        order.append(n)

    for n in sorted(src):
        visit(n)
    return order


def vm_lines(config, libs):
    # One fresh VM: everything it printed.
    out = subprocess.run(["node", VM_RUNNER, VM_SCRIPT, json.dumps(config)] + libs,
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    if out.returncode or "BENCH " not in out.stdout:
        raise RuntimeError("VM run failed (%s): %s" % (config["mode"], (out.stderr or out.stdout)[-800:]))
    return out.stdout.splitlines()


def vm_run(config, libs):
    return [json.loads(line[6:]) for line in vm_lines(config, libs) if line.startswith("BENCH ")]


_QSTR = re.compile(r"qstr pool: n_pool=\d+, n_qstr=(\d+), n_str_data_bytes=(\d+), n_total_bytes=(\d+)")


def per_module(modules, libs):
    # -> [{"module", "bytes"} | {"module", "skipped"}], the qstr table's growth
    # spread evenly over the qstrs each module added.
    res, qs = [], []
    for line in vm_lines({"mode": "modules", "modules": modules}, libs):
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


def check_node():
    if not os.path.isdir(os.path.join(ROOT, "tests", "vm", "node_modules")):
        raise RuntimeError("the MicroPython VM is not installed (make node)")


def run(quick=False):
    check_node()
    lib = compile_tree("mpy")
    own = import_order()
    per = per_module(list(MICRODOT_MODULES) + own, [lib])
    run_ms = 300 if quick else 1500
    app = vm_run({"mode": "app", "run_ms": run_ms}, [lib])[0]
    bare = vm_run({"mode": "bare"}, [lib])[0]["bare"]
    if app.get("failure"):
        raise RuntimeError("the app failed in the VM: %s" % app["failure"])
    mods = [r for r in per if "bytes" in r and r["module"].startswith(PACKAGE)]
    md = sum(r["bytes"] for r in per if "bytes" in r and not r["module"].startswith(PACKAGE))
    pkg = sum(r["bytes"] for r in mods)
    skipped = [r["module"] for r in per if "skipped" in r]
    rows = [
        Row(SECTION, "whole app running (incl. microdot), KiB", app["app"] / KIB, "",
            "bare microdot app", bare / KIB).at_most(APP_BUDGET / KIB, "64 KiB"),
        Row(SECTION, "%s imported (%d modules), KiB" % (PACKAGE, len(mods)), pkg / KIB, "",
            "microdot imported", md / KIB).at_most(PACKAGE_BUDGET / KIB, "32 KiB"),
    ]
    for r in sorted(mods, key=lambda r: -r["bytes"])[:5]:
        rows.append(Row(SECTION, "  %s, KiB" % r["module"], r["bytes"] / KIB, "", "share of package", pkg / KIB))
    if skipped:
        notes.append("heap: not loadable in the VM (hardware or aioble): %s" % ", ".join(skipped))
    notes.append("heap: the app ran %d ms with its tasks, served %d requests; per-module figures: own code"
                 " and data, dependencies loaded first" % (run_ms, len(app["served"])))
    return rows
