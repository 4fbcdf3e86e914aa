# The device package's import rule, checked on the host by walking every
# module's imports (AST; nothing is imported). The layers, lowest first:
#   core       __init__ (VERSION), compat, errors, parse, state, settings/,
#              board/, safety/, battery/, radio/, reboot, clients
#   drivers    st3215/ (the servo bus), hw/ (the board interface)
#   services   commands/ (the one command layer), ota/
#   front ends http/, console/, ble/, mqtt/, bridge, display
#   root       app, wiring, main (the wiring: may import anything)
# The rule:
#   - a module imports, at module level, nothing of a layer above its own
#     (a part: its face, its siblings, the core and the layers up to its
#     own); core modules import only the core, at any time;
#   - a face (__init__.py) imports its own parts only inside functions, so
#     loading a face loads none of its parts, and it defines no name that a
#     part's import would overwrite (`from .x import y` binds the face's `x`);
#     its opening comment names each of its parts (x.py, or x/ for a folder);
#   - no front end imports another front end, not even inside a function;
#   - hw/ imports nothing above it (the core and the servo bus), at any time;
#   - no module imports another module's private names (`_x`), and a part
#     reads no private attribute of its face;
#   - no cycle among module-level imports (importing a.b runs a first);
#   - main.py's first import (the app slot's choice) loads nothing of the
#     package beyond its own module and the faces above it, which import
#     nothing: it runs before the slot's package is chosen.
import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIB = os.path.join(ROOT, "lib")
PACKAGE = "esp32motor"

CORE = ("", "compat", "errors", "parse", "state", "settings", "board", "safety", "battery", "radio", "reboot",
        "clients")
LAYERS = (
    ("core", CORE),
    ("drivers", ("st3215", "hw")),
    ("services", ("commands", "ota")),
    ("front ends", ("http", "console", "ble", "mqtt", "bridge", "display")),
    ("root", ("app", "wiring", "main")),
)
# Modules whose layer is not their folder's: the boot record and the app
# slot's choice imports nothing of the package (it runs before the package is
# chosen) and safe mode keeps its count in the same record, so it is core.
UNITS = {"ota.appslot": ""}
# The app slot's choice: imported by main.py before the package is chosen.
FIRST_IMPORT = "ota"
# The imports against the layers, inside a function: the board's entry
# (ota.start, run by main.py) starts the app it chose; appslot.start, the
# entry an earlier release's main.py names, runs ota.start.
ENTRY = (("ota", "main"), ("ota.appslot", "ota"))


def find_modules(lib, package):
    # -> {dotted name: (path, is_package)}
    out = {}
    top = os.path.join(lib, package)
    for folder, dirs, names in os.walk(top):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for n in sorted(names):
            if not n.endswith(".py"):
                continue
            rel = os.path.relpath(os.path.join(folder, n), lib)[:-3].replace(os.sep, ".")
            if rel.endswith(".__init__"):
                out[rel[: -len(".__init__")]] = (os.path.join(folder, n), True)
            else:
                out[rel] = (os.path.join(folder, n), False)
    return out


class Import:
    def __init__(self, source, target, lazy, line, names=()):
        self.source, self.target, self.lazy, self.line, self.names = source, target, lazy, line, names


def _resolve(name, is_pkg, node):
    if not node.level:
        return node.module or ""
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def read_imports(name, path, is_pkg, modules):
    # -> [Import] of modules of the package, each marked lazy when inside a
    # function; `from a import b` names a.b when that is a module.
    with open(path) as f:
        tree = ast.parse(f.read(), path)
    out = []

    def visit(node, lazy):
        for child in ast.iter_child_nodes(node):
            inner = lazy or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for a in child.names:
                    if a.name in modules:
                        out.append(Import(name, a.name, lazy, child.lineno))
            elif isinstance(child, ast.ImportFrom):
                base = _resolve(name, is_pkg, child)
                if base not in modules:
                    continue
                plain = []
                for a in child.names:
                    sub = base + "." + a.name
                    if sub in modules:
                        out.append(Import(name, sub, lazy, child.lineno))
                    else:
                        plain.append(a.name)
                if plain:
                    out.append(Import(name, base, lazy, child.lineno, tuple(plain)))
            visit(child, inner)

    visit(tree, False)
    return out, tree


def unit_of(name, package=PACKAGE, units=None):
    # The first name below the package, unless UNITS says otherwise.
    rel = name[len(package) + 1:]
    if not rel:
        return ""
    units = UNITS if units is None else units
    if rel in units:
        return units[rel]
    top = rel.split(".")[0]
    return units.get(top, top)


def face_of(name, modules):
    # The subpackage a part belongs to, or None for a face or a top-level module.
    if modules[name][1]:
        return None
    parent = name.rpartition(".")[0]
    return parent if parent.count(".") >= 1 else None


def layer_of(unit, layers):
    for i, (_, units) in enumerate(layers):
        if unit in units:
            return i
    return None


def check(lib=LIB, package=PACKAGE, layers=LAYERS, units=None, first_import=FIRST_IMPORT, entry=ENTRY):
    # -> sorted list of violations, each a short sentence naming the file.
    modules = find_modules(lib, package)
    imports, trees = {}, {}
    for name, (path, is_pkg) in modules.items():
        imports[name], trees[name] = read_imports(name, path, is_pkg, modules)
    core = set(layers[0][1])
    front = set(layers[[n for n, _ in layers].index("front ends")][1])
    bad = set()

    def where(imp):
        return imp.source

    for name in modules:
        u = unit_of(name, package, units)
        lay = layer_of(u, layers)
        if lay is None:
            bad.add("%s: unit %r is in no layer (add it to LAYERS)" % (name, u))
            continue
        face = name if modules[name][1] and name != package else None
        for imp in imports[name]:
            t = imp.target
            tu = unit_of(t, package, units)
            tl = layer_of(tu, layers)
            if tl is None:
                continue  # reported for the target itself
            if imp.lazy and (name[len(package) + 1:], t[len(package) + 1:]) in entry:
                continue
            if tu == u:
                if face and t.startswith(face + ".") and not imp.lazy:
                    bad.add("%s: the face %s imports its part %s at module level" % (where(imp), face, t))
            elif not imp.lazy and tl > lay:
                bad.add("%s: %s (%s) imports %s (%s) at module level" % (
                    where(imp), u, layers[lay][0], t, layers[tl][0]))
            if tu != u and u in front and tu in front:
                bad.add("%s: front end %s imports front end %s" % (where(imp), u, tu))
            if tu != u and u in core and tu not in core:
                bad.add("%s: core %s imports %s (%s)" % (where(imp), u, t, layers[tl][0]))
            if u == "hw" and tu not in core and tu not in ("hw", "st3215"):
                bad.add("%s: hw imports %s, above it" % (where(imp), t))
            for n in imp.names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.add("%s: imports the private name %s from %s" % (where(imp), n, t))
        own = face_of(name, modules)
        if own:
            bad.update(_private_reads(name, trees[name], imports[name], own))
        if modules[name][1]:
            parts = [m.rpartition(".")[2] for m in modules if m.rpartition(".")[0] == name]
            for n in _top_level_names(trees[name]):
                if n in parts:
                    bad.add("%s: the face defines %r, which importing its part %s.%s overwrites" % (name, n, name, n))
            if name != package:
                said = _opening_comment(modules[name][0])
                for n in parts:
                    if (n + "/" if modules[name + "." + n][1] else n + ".py") not in said:
                        bad.add("%s: the face's opening comment does not name its part %s" % (name, n))
    bad.update(_cycles(modules, imports))
    if first_import:
        bad.update(_first_import(package + "." + first_import, modules, imports))
    return sorted(bad)


def _opening_comment(path):
    lines = []
    with open(path) as f:
        for line in f:
            if not line.startswith("#"):
                break
            lines.append(line)
    return "".join(lines)


def _top_level_names(tree):
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            yield node.name
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    yield t.id


def _private_reads(name, tree, imports, face):
    # A part that holds its face as a module (`from .. import http as h`)
    # reads no `h._x`.
    aliases = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            for a in node.names:
                full = a.name if isinstance(node, ast.Import) else None
                if isinstance(node, ast.ImportFrom) and a.name == face.rpartition(".")[2]:
                    full = face
                if full == face:
                    aliases.add(a.asname or a.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            if node.attr.startswith("_") and not node.attr.startswith("__"):
                yield "%s: reads the private %s.%s of its face" % (name, face, node.attr)


def _edges(modules, imports):
    # Module-level imports, each also running the faces above its target.
    graph = dict((m, set()) for m in modules)
    for name, imps in imports.items():
        for imp in imps:
            if imp.lazy:
                continue
            t = imp.target
            while t:
                if t != name and t in modules:
                    graph[name].add(t)
                t = t.rpartition(".")[0]
    return graph


def _cycles(modules, imports):
    # Tarjan's strongly connected components; each one of two or more
    # modules is a circle.
    graph = _edges(modules, imports)
    index, low, stack, on, found = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append("import circle: " + " <-> ".join(sorted(comp)))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def _first_import(first, modules, imports):
    if first not in modules:
        return ["%s: the first import is missing" % first]
    allowed = set()
    t = first
    while t:
        allowed.add(t)
        t = t.rpartition(".")[0]
    graph = _edges(modules, imports)
    seen, todo = set(), [first]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(graph[m])
    return ["%s: main.py's first import loads %s" % (first, m) for m in sorted(seen - allowed)]


# The rooms' violations still open (see the comment at the top).
def test_the_device_package_keeps_the_import_rule():
    assert check() == []


# --- the checker on a small synthetic package -------------------------------

def _tree(tmp_path, files):
    for rel, text in files.items():
        p = tmp_path / "pkg" / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return str(tmp_path)


_LAYERS = (
    ("core", ("", "errors", "board")),
    ("drivers", ("hw",)),
    ("services", ("commands",)),
    ("front ends", ("http", "ble")),
    ("root", ("app",)),
)
_CLEAN = {
    "__init__.py": "VERSION = '1'\n",
    "errors.py": "class CommandError(Exception):\n    pass\n",
    "board/__init__.py": "# the board; part: overrides.py\nfrom ..errors import CommandError\n\ndef apply():\n    from .overrides import run\n    return run()\n",
    "board/overrides.py": "from . import apply as _unused  # noqa\nfrom ..errors import CommandError\n\ndef run():\n    pass\n",
    "hw/__init__.py": "from ..errors import CommandError\n",
    "commands/__init__.py": "# commands; part: st.py\nfrom .. import VERSION\nfrom ..board import apply\n\ndef load_st():\n    from . import st\n    return st\n",
    "commands/st.py": "from . import apply\nfrom ..errors import CommandError\n",
    "http/__init__.py": "# http; part: setup.py\nfrom ..commands import apply\n\ndef load_setup():\n    from .setup import routes\n    return routes\n",
    "http/setup.py": "from . import setup\nfrom ..errors import CommandError\nroutes = ()\n",
    "ble/__init__.py": "from ..errors import CommandError\n",
    "app.py": "from . import ble, http\nfrom .hw import CommandError\n",
    "appslot.py": "import json\n",
}


def test_the_checker_passes_a_clean_tree(tmp_path):
    lib = _tree(tmp_path, _CLEAN)
    assert check(lib, "pkg", _LAYERS, {"appslot": ""}, "appslot") == []


@pytest.mark.parametrize("rel,text,expect", [
    ("board/__init__.py", "from .overrides import run\n", "the face pkg.board imports its part pkg.board.overrides"),
    ("http/setup.py", "from ..ble import CommandError\n", "front end http imports front end ble"),
    ("http/setup.py", "def f():\n    from .. import ble\n", "front end http imports front end ble"),
    ("http/setup.py", "from ..app import x\n", "http (front ends) imports pkg.app (root) at module level"),
    ("commands/st.py", "from ..http import apply\n", "commands (services) imports pkg.http (front ends)"),
    ("errors.py", "def f():\n    from .commands import st\n", "core errors imports pkg.commands"),
    ("hw/__init__.py", "def ble():\n    from ..ble import CommandError\n", "hw imports pkg.ble, above it"),
    ("commands/st.py", "from . import _private\n", "imports the private name _private from pkg.commands"),
    ("http/setup.py", "from .. import http as face\nx = face._hidden\n", "reads the private pkg.http._hidden"),
    ("board/__init__.py", "overrides = 1\n", "the face defines 'overrides'"),
    ("errors.py", "from .board import apply\n", "import circle: pkg.board <-> pkg.errors"),
    ("appslot.py", "import json\nfrom .errors import CommandError\n", "main.py's first import loads pkg.errors"),
    ("radio.py", "x = 1\n", "unit 'radio' is in no layer"),
    ("http/routes.py", "x = 1\n", "pkg.http: the face's opening comment does not name its part routes"),
])
def test_the_checker_finds_each_kind_of_violation(tmp_path, rel, text, expect):
    files = dict(_CLEAN)
    files[rel] = files.get(rel, "") + text
    got = check(_tree(tmp_path, files), "pkg", _LAYERS, {"appslot": ""}, "appslot")
    assert [v for v in got if expect in v], got
