# What a frozen firmware keeps in flash that a ROM filesystem image loads
# into RAM, for the heap bench's frozen-image rows (heap_bench.py): the names
# (qstrs) and the constant tables of every module the manifest freezes.
#
# Read from MicroPython v1.28's source:
# - py/persistentcode.c, .mpy v6: a 4-byte header, vuint n_qstr, vuint
#   n_obj, then per qstr a vuint whose low bit marks an index into the
#   firmware's static list, else len << 1 followed by len bytes and a NUL;
#   then the n_obj constant objects (a type byte, a vuint length or count,
#   the data, a NUL after str/bytes).
# - tools/mpy-tool.py (freeze_mpy): every qstr of every frozen module, and
#   every str constant shorter than PERSISTENT_STR_INTERN_THRESHOLD, goes
#   into the firmware's sorted qstr pool in flash; the module's constant
#   tables are const C arrays.
# - py/builtinimport.c: a frozen module's __file__ is its frozen name
#   ("esp32motor/app.py", the name mpy-cross stored as qstr 0); a module
#   loaded from a filesystem interns its path ("/rom/esp32motor/app.mpy").
# - py/qstr.c: interned names live in pools; a full pool is followed by one
#   twice its size (the first dynamic pool twice the alloc of the last
#   static one, at least MICROPY_ALLOC_QSTR_ENTRIES_INIT); a pool is a
#   qstr_pool_t header and per entry a pointer, a hash and a length. Names
#   whose data is not already in memory that lasts (a ROM image's is) are
#   copied into chunks of at least MICROPY_ALLOC_QSTR_CHUNK_INIT bytes, each
#   name len + 1, a full chunk grown in place by the next name.
# - py/bc.h (mp_module_context_alloc_tables): a loaded .mpy's qstr table
#   (2 bytes a name, padded to a word) and object table (a word an object)
#   are one heap block; a frozen module's point into flash.
import os

PERSISTENT_STR_INTERN_THRESHOLD = 25  # mpy-tool.py
ALLOC_QSTR_ENTRIES_INIT = 10          # qstr.c
ALLOC_QSTR_CHUNK_INIT = 128           # py/mpconfig.h
# The 32-bit VM (and the ESP32): 4-byte words and pointers, 16-byte GC blocks,
# MICROPY_QSTR_BYTES_IN_HASH = 2 (both are at least the EXTRA_FEATURES ROM
# level), 1 byte of length. The bench checks the pool model against the
# VM's own figures (qstr_info) before it uses it.
WORD = 4
BLOCK = 16
POOL_HEADER = 6 * WORD  # prev, total_prev_len|is_sorted, alloc, len, hashes, lengths
POOL_ENTRY = WORD + 2 + 1
# The first dynamic pool's size: twice the VM's frozen pool's alloc, which
# mpy-tool sets to min(its entries, 10).
FIRST_POOL = 2 * ALLOC_QSTR_ENTRIES_INIT

_OBJ_STR, _OBJ_BYTES, _OBJ_TUPLE = 5, 6, 10
_OBJ_NO_DATA = (0, 1, 2, 3, 4)  # the fun table, None, False, True, Ellipsis


def _uint(data, i):
    n = 0
    while True:
        b = data[i]
        i += 1
        n = (n << 7) | (b & 0x7F)
        if not b & 0x80:
            return n, i


def _obj(data, i):
    kind = data[i]
    i += 1
    if kind in _OBJ_NO_DATA:
        return (kind, None), i
    n, i = _uint(data, i)
    if kind == _OBJ_TUPLE:
        items = []
        for _ in range(n):
            item, i = _obj(data, i)
            items.append(item)
        return (kind, items), i
    value = bytes(data[i:i + n])
    i += n
    if kind in (_OBJ_STR, _OBJ_BYTES):
        if data[i] != 0:
            raise ValueError("a str/bytes constant without its NUL")
        i += 1
    return (kind, value.decode() if kind == _OBJ_STR else value), i


def read_mpy(data):
    # -> {"names": [str, ...] (the module's own qstrs, in table order),
    #     "static": [index, ...] (names the firmware holds by index),
    #     "n_qstr", "n_obj", "objects": [(type, value), ...]}
    if len(data) < 4 or data[0:1] != b"M" or data[1] != 6:
        raise ValueError("not a .mpy v6 file")
    if data[2] & 0x40:
        raise ValueError("a .mpy with architecture flags (native code)")
    i = 4
    n_qstr, i = _uint(data, i)
    n_obj, i = _uint(data, i)
    names, static = [], []
    for _ in range(n_qstr):
        n, i = _uint(data, i)
        if n & 1:
            static.append(n >> 1)
            continue
        n >>= 1
        if data[i + n] != 0:
            raise ValueError("a qstr without its NUL")
        names.append(bytes(data[i:i + n]).decode())
        i += n + 1
    objects = []
    for _ in range(n_obj):
        o, i = _obj(data, i)
        objects.append(o)
    return {"names": names, "static": static, "n_qstr": n_qstr, "n_obj": n_obj, "objects": objects}


def tree_mpys(tree):
    # {frozen name ("esp32motor/app.py"): read_mpy(...)} of every .mpy under
    # `tree`, named as the manifest freezes them (its path with .py).
    out = {}
    for folder, dirs, files in os.walk(tree):
        dirs.sort()
        for n in sorted(files):
            if n.endswith(".mpy"):
                path = os.path.join(folder, n)
                with open(path, "rb") as f:
                    m = read_mpy(f.read())
                rel = os.path.relpath(path, tree).replace(os.sep, "/")
                out[rel[:-4] + ".py"] = m
    return out


def frozen_names(mpys):
    # The names mpy-tool puts into a frozen firmware's qstr pool in flash.
    got = set()

    def consts(objects):
        for kind, v in objects:
            if kind == _OBJ_TUPLE:
                consts(v)
            elif kind == _OBJ_STR and len(v) < PERSISTENT_STR_INTERN_THRESHOLD:
                got.add(v)

    for m in mpys.values():
        got.update(m["names"])
        consts(m["objects"])
    return got


def frozen_file(name, mount="/rom/"):
    # The path a filesystem import interns as a module's __file__ -> the
    # frozen name that a frozen build uses instead (None for other names).
    if name.startswith(mount) and name.endswith(".mpy"):
        return name[len(mount):-4] + ".py"
    return None


def stays_dynamic(names, static):
    # The dynamic names (a qstr dump) a frozen build would still intern.
    return [q for q in names if q not in static and frozen_file(q) not in static]


def _blocks(n):
    return -(-n // BLOCK) * BLOCK


def pools(n, first=FIRST_POOL):
    # -> [alloc, ...]: the dynamic pools holding n names.
    out, room, alloc = [], 0, first
    while room < n:
        out.append(alloc)
        room += alloc
        alloc *= 2
    return out


def pool_bytes(n, first=FIRST_POOL):
    # The heap the dynamic pools take for n names (each pool one block run).
    return sum(_blocks(POOL_HEADER + POOL_ENTRY * a) for a in pools(n, first))


def chunk_bytes(lengths):
    # The heap for the data of names interned into a fresh chunk (each name
    # len + 1 bytes, a full chunk grown in place by the next name; its unused
    # tail counts, it is allocated). A grow that fails in place starts a new
    # chunk instead, which this does not model (at most a chunk's tail more).
    used = sum(n + 1 for n in lengths)
    return _blocks(max(ALLOC_QSTR_CHUNK_INIT, used)) if used else 0


def held_bytes(m):
    # What a module loaded from a ROM image holds on the heap that its frozen
    # form keeps in flash, besides names: its qstr and object tables (one
    # block run) and the constants persistentcode.c's load_obj allocates
    # whatever the image (bytes objects, tuples). A str constant becomes an
    # object only if no qstr of its text exists at load time, which depends
    # on what loaded before: those, floats and long ints stay counted (too
    # much is the safe side), and so do the raw-code structures the loader
    # allocates, of which the functions keep only some.
    nq = (m["n_qstr"] * 2 + WORD - 1) // WORD
    return _blocks((nq + m["n_obj"]) * WORD) + _objects_bytes(m["objects"])


def _objects_bytes(objects):
    n = 0
    for kind, v in objects:
        if kind == _OBJ_BYTES and v:
            n += _blocks(4 * WORD)  # mp_obj_str_t: base, hash, len, data
        elif kind == _OBJ_TUPLE and v:
            n += _blocks(2 * WORD + WORD * len(v)) + _objects_bytes(v)
    return n


def phase(d0, d1, files0, files1, mpys, static):
    # Between two dumps of a ROM image run (parse_dumps, with the image's
    # module files loaded at each): what the run spent on names (the pools'
    # growth as qstr_info measured it, plus the data of the new names not
    # read from the image: theirs stays in the image) and on what held_bytes
    # counts; and what a frozen build would spend on names instead (pool_bytes
    # and chunk_bytes for the names it would still intern).
    for d in (d0, d1):
        measured = d["n_total_bytes"] - d["n_str_data_bytes"]
        if pool_bytes(d["n_qstr"]) != measured:
            raise RuntimeError("the qstr pool model gives %d bytes for %d names, the VM %d"
                               % (pool_bytes(d["n_qstr"]), d["n_qstr"], measured))
    seen = set(d0["names"])
    new = [q for q in d1["names"] if q not in seen]
    in_image = set()
    for m in mpys.values():
        in_image.update(m["names"])
    ram_data = sum(len(q.encode()) + 1 for q in new if q not in in_image)
    pools = (d1["n_total_bytes"] - d1["n_str_data_bytes"]) - (d0["n_total_bytes"] - d0["n_str_data_bytes"])
    base = len(stays_dynamic(d0["names"], static))
    stay = stays_dynamic(new, static)
    frozen = pool_bytes(base + len(stay)) - pool_bytes(base) + chunk_bytes(len(q.encode()) for q in stay)
    held = sum(held_bytes(mpys[frozen_file(f)]) for f in set(files1) - set(files0))
    return {"romfs_names": pools + ram_data, "held": held, "frozen_names": frozen, "new": len(new), "stay": stay}


def frozen_figure(romfs, p):
    # A ROM image run's heap figure -> the frozen build's.
    return romfs - p["romfs_names"] - p["held"] + p["frozen_names"]


def source_names(folder, package, mount):
    # Every name and string constant in the .py files of `folder` (a package
    # the VM loads as source), their module names and paths: which of the
    # names that stay dynamic are that package's.
    import ast

    out = set()
    for n in sorted(os.listdir(folder)):
        if not n.endswith(".py"):
            continue
        out.update((package + "." + n[:-3], mount + n))
        with open(os.path.join(folder, n)) as f:
            tree = ast.parse(f.read())
        for node in ast.walk(tree):
            for field in ("id", "attr", "name", "arg", "asname", "module"):
                v = getattr(node, field, None)
                if isinstance(v, str):
                    out.add(v)
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                out.add(node.value)
    return out


def kinds(names, simulated=()):
    # The stay-dynamic names in kinds, for the bench's notes; `simulated`:
    # the simulated board's names (source_names).
    sim = "of the simulated board (source in the VM; a board's hardware layer is frozen or firmware)"
    out = {"module names built at import": [], "one-character strings (chr)": [], sim: [], "other": []}
    for q in names:
        parts = q.split(".")
        if len(q) == 1:
            out["one-character strings (chr)"].append(q)
        elif len(parts) > 1 and all(p.isidentifier() for p in parts) and parts[0] != "simulator":
            out["module names built at import"].append(q)
        elif q in simulated:
            out[sim].append(q)
        else:
            out["other"].append(q)
    return out


def parse_dumps(lines):
    # The dumps vm_heap.py prints: "QSTRS <tag>", qstr_info(1)'s summary line
    # ("qstr pool: n_pool=.., n_qstr=.., n_str_data_bytes=.., n_total_bytes=..")
    # and a "Q(<name>)" line per dynamic name, then "QSTRS end". A name may
    # hold line breaks: a line that does not start with "Q(" continues the
    # name before it. qstr_info prints through the C printer, which sends each
    # "\n" as "\r\n" (Python's print does not): one "\r" before each break is
    # the printer's. -> {tag: {"n_pool", "n_qstr", ..., "names": [...]}}
    out, cur = {}, None
    for line in lines:
        if cur is not None and line.endswith("\r"):
            line = line[:-1]
        if line == "QSTRS end":
            if cur is None:
                raise ValueError("a qstr dump's end without its start")
            tag = cur.pop("tag")
            out[tag] = _checked(tag, cur)
            cur = None
        elif line.startswith("QSTRS "):
            if cur is not None:
                raise ValueError("qstr dump %s: no end line" % cur["tag"])
            cur = {"tag": line[6:], "names": []}
        elif cur is None:
            continue
        elif line.startswith("qstr pool: "):
            for part in line[11:].split(","):
                k, v = part.strip().split("=")
                cur[k] = int(v)
        elif line.startswith("Q("):
            cur["names"].append(line[2:])
        elif cur["names"]:
            cur["names"][-1] += "\n" + line
    if cur is not None:
        raise ValueError("qstr dump %s: no end line" % cur["tag"])
    return out


def _checked(tag, cur):
    names = []
    for q in cur["names"]:
        if not q.endswith(")"):
            raise ValueError("qstr dump %s: a line without its ')': %r" % (tag, q))
        names.append(q[:-1])
    if cur.get("n_qstr") != len(names):
        raise ValueError("qstr dump %s: %d names for n_qstr=%s" % (tag, len(names), cur.get("n_qstr")))
    cur["names"] = names
    return cur
