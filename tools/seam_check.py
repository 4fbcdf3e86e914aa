#!/usr/bin/env python3
# The hardware seam, checked statically: mypy over the device package with
# the published MicroPython esp32 stubs (machine, network, bluetooth, esp32,
# time, select) and MicroPython's own stdlib stubs as its typeshed (not
# CPython's), so every call into the port's API must resolve with the right
# arguments. Scoped to that seam: an error counts only when it names one of
# those modules or something they define; the package's own style (no
# annotations, None defaults) is not the question. The CPython halves of the
# `try: <MicroPython> except ImportError: <CPython>` blocks are skipped.
# What it cannot check is in the README ("The hardware seam, checked").
import argparse
import ast
import os
import re
import subprocess
import sys
from importlib import metadata

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEAM = ("machine", "network", "bluetooth", "esp32", "time", "select")
# what those stubs need besides themselves
HELPERS = ("micropython.pyi", "_mpy_shed", "vfs.pyi")


def _dist_root(name, marker):
    # The folder a distribution installed `marker` into.
    d = metadata.distribution(name)
    for f in d.files or ():
        if str(f).replace(os.sep, "/") == marker:
            return os.path.dirname(str(d.locate_file(f)))
    raise SystemExit("seam check: %s has no %s (make venv installs it)" % (name, marker))


def stub_dirs(build):
    # -> (mypy_path, custom typeshed): the esp32 stubs of the seam linked
    # into build/seam-stubs/ (the site-packages folder holds CPython
    # packages mypy must not see); the stdlib stubs' folder as it is.
    esp32 = _dist_root("micropython-esp32-esp32_generic-stubs", "machine.pyi")
    stdlib = os.path.dirname(_dist_root("micropython-stdlib-stubs", "stdlib/VERSIONS"))
    out = os.path.join(build, "seam-stubs")
    os.makedirs(out, exist_ok=True)
    for name in [m + ".pyi" for m in SEAM] + list(HELPERS):
        link, target = os.path.join(out, name), os.path.join(esp32, name)
        if os.path.realpath(link) != os.path.realpath(target):
            if os.path.lexists(link):
                os.unlink(link)
            os.symlink(target, link)
    return out, stdlib


def seam_names(stubs):
    # Every top-level name the seam's stubs define (classes, functions,
    # constants): an error naming one is about the seam.
    names = set(SEAM)
    for m in SEAM:
        with open(os.path.join(stubs, m + ".pyi")) as f:
            tree = ast.parse(f.read())
        for node in tree.body:
            if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                names.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                    if isinstance(t, ast.Name):
                        names.add(t.id)
    return names


def cpython_lines(path):
    # The lines of `except ImportError:` handlers: the CPython fallbacks.
    with open(path) as f:
        tree = ast.parse(f.read())
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try):
            for h in node.handlers:
                if isinstance(h.type, ast.Name) and h.type.id == "ImportError":
                    for n in h.body:
                        lines.update(range(n.lineno, (n.end_lineno or n.lineno) + 1))
    return lines


# Where the stubs are wrong about the port, checked against its source: the
# error, the source line it is excused on, and why.
STUB_MISTAKES = (
    # esp32.pyi types Partition(id) as a label only; ports/esp32/esp32_partition.c
    # takes Partition.BOOT and Partition.RUNNING too (the stub's own docstring
    # shows Partition(Partition.RUNNING)).
    ('Argument 1 to "Partition" has incompatible type "int"; expected "str"',
     re.compile(r"\bPartition\(Partition\.(BOOT|RUNNING)\)")),
)


def _stub_mistake(path, lineno, msg):
    for said, line in STUB_MISTAKES:
        if msg == said:
            with open(path) as f:
                if line.search(f.read().splitlines()[lineno - 1]):
                    return True
    return False


_ERROR = re.compile(r"^(?P<path>[^:]+):(?P<line>\d+): error: (?P<msg>.*?)(  \[(?P<code>[a-z-]+)\])?$")


def _seam_attribute(path, lineno, msg):
    # mypy names no module in 'Module has no attribute "X"' for `machine.X`:
    # the line tells which module it was.
    m = re.match(r'Module has no attribute "(\w+)"', msg)
    if not m:
        return False
    with open(path) as f:
        line = f.read().splitlines()[lineno - 1]
    return re.search(r"\b(%s)\.%s\b" % ("|".join(SEAM), m.group(1)), line) is not None


def check(package_dir, build):
    # -> (errors about the seam, mypy's exit status)
    stubs, typeshed = stub_dirs(build)
    cache = os.path.join(build, "seam-cache")
    cmd = [sys.executable, "-m", "mypy", "--custom-typeshed-dir", typeshed, "--no-site-packages",
           "--check-untyped-defs", "--ignore-missing-imports", "--follow-imports", "silent",
           "--no-error-summary", "--show-absolute-path", "--cache-dir", cache,
           "-p", os.path.basename(package_dir)]
    env = dict(os.environ, MYPYPATH=stubs)
    r = subprocess.run(cmd, cwd=os.path.dirname(package_dir), env=env, capture_output=True, text=True)
    if r.returncode not in (0, 1) or "INTERNAL ERROR" in r.stdout + r.stderr:
        raise SystemExit("seam check: mypy failed:\n" + r.stdout + r.stderr)
    names = seam_names(stubs)
    # "X", "X.y" or "type[X]" (a class attribute)
    mentions = re.compile(r'"(type\[)?(%s)(\.[A-Za-z_]\w*)*\]?"' % "|".join(sorted(map(re.escape, names))))
    fallbacks = {}
    found = []
    root = os.path.realpath(package_dir) + os.sep
    for line in r.stdout.splitlines():
        m = _ERROR.match(line)
        if not m or not os.path.realpath(m.group("path")).startswith(root):
            continue  # a note, or the stubs' own complaints
        path = m.group("path")
        if path not in fallbacks:
            fallbacks[path] = cpython_lines(path)
        if int(m.group("line")) in fallbacks[path] or _stub_mistake(path, int(m.group("line")), m.group("msg")):
            continue
        if mentions.search(m.group("msg")) or _seam_attribute(path, int(m.group("line")), m.group("msg")):
            found.append("%s:%s: %s" % (os.path.relpath(path, os.path.dirname(package_dir)), m.group("line"),
                                        m.group("msg")))
    return found


def main(argv=None):
    p = argparse.ArgumentParser(description="Check the device package's calls into the MicroPython port's API.")
    p.add_argument("--package", default=os.path.join(ROOT, "lib", "esp32motor"), help="the package folder")
    p.add_argument("--build", default=os.path.join(ROOT, "build"), help="where the stub links and cache go")
    args = p.parse_args(argv)
    found = check(os.path.abspath(args.package), args.build)
    for f in found:
        print(f)
    print("seam check: %d wrong calls into %s (mypy, MicroPython esp32 stubs)"
          % (len(found), ", ".join(SEAM)))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
