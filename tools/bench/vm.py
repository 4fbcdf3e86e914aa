# The MicroPython VM side of the benchmarks: the package and microdot
# compiled with the pinned mpy-cross (as a board deployed with mpremote
# loads them), the package's import order, and one fresh VM per run
# (tests/vm/bench.mjs) whose "BENCH <json>" lines come back as dicts.
import ast
import json
import os
import subprocess

from common import ROOT

PACKAGE = "esp32motor"
MICRODOT_FILES = ("__init__.py", "microdot.py", "helpers.py", "websocket.py")  # what deploy.py installs
MICRODOT_MODULES = ("microdot", "microdot.helpers", "microdot.websocket")
OUT = os.path.join(ROOT, "build", "bench")
RUNNER = os.path.join(ROOT, "tests", "vm", "bench.mjs")
HERE = os.path.dirname(os.path.abspath(__file__))


def check_node():
    if not os.path.isdir(os.path.join(ROOT, "tests", "vm", "node_modules")):
        raise RuntimeError("the MicroPython VM is not installed (make node)")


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


def package_data():
    # The package's other files (the page), which a deploy copies too.
    lib = os.path.join(ROOT, "lib")
    out = []
    for folder, dirs, names in os.walk(os.path.join(lib, PACKAGE)):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        out += [os.path.join(folder, n) for n in sorted(names) if not n.endswith((".py", ".pyc"))]
    return out


def subpackage(name):
    # The subpackage a module belongs to ("http" for esp32motor.http.ws and
    # for esp32motor.http itself), or None for a top-level module.
    parts = name.split(".")
    if len(parts) > 2:
        return parts[1]
    if len(parts) == 2 and package_sources()[name].endswith("__init__.py"):
        return parts[1]
    return None


def compile_tree(kind="mpy"):
    # build/bench/<kind>/: the package and microdot as .mpy (or as sources),
    # with the page.
    dst_root = os.path.join(OUT, kind)
    lib = os.path.join(ROOT, "lib")
    for src in package_data():
        dst = os.path.join(dst_root, os.path.relpath(src, lib))
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        with open(src, "rb") as f, open(dst, "wb") as g:
            g.write(f.read())
    files = [(src, os.path.relpath(src, lib)) for src in package_sources().values()]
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
    # a module moved or renamed since the last build leaves nothing behind
    # (it would still load, or shadow the package it moved into)
    made = {os.path.relpath(p, lib).replace(os.sep, "/") for p in package_data()}
    made.update(rel if kind == "py" else rel[:-3] + ".mpy" for _, rel in files)
    for folder, _, names in os.walk(dst_root, topdown=False):
        for n in names:
            if os.path.relpath(os.path.join(folder, n), dst_root).replace(os.sep, "/") not in made:
                os.remove(os.path.join(folder, n))
        if folder != dst_root and not os.listdir(folder):
            os.rmdir(folder)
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


def lines(script, config, libs):
    # One fresh VM running tools/bench/<script>: everything it printed.
    check_node()
    # --expose-gc: vm_heap.py runs JavaScript's collector (see its used()).
    # Split at "\n" only: a qstr dump (vm_heap.dump_qstrs) prints names that
    # hold "\r", "\x0b" or "\x1c", which universal newlines would split.
    out = subprocess.run(["node", "--expose-gc", RUNNER, os.path.join(HERE, script), json.dumps(config)] + libs,
                         capture_output=True, cwd=ROOT, timeout=300)
    stdout, stderr = (b.decode("utf-8", "replace") for b in (out.stdout, out.stderr))
    if out.returncode or "BENCH " not in stdout:
        raise RuntimeError("VM run failed (%s %s): %s" % (script, config.get("mode", ""), (stderr or stdout)[-800:]))
    return stdout.split("\n")


def run(script, config, libs):
    return [json.loads(line[6:]) for line in lines(script, config, libs) if line.startswith("BENCH ")]
