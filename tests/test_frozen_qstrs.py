# The heap bench's frozen-image figure (tools/bench/frozen_qstrs.py): the
# .mpy qstr-table reader against a module compiled by the pinned mpy-cross,
# and the pool, chunk and table models against figures worked out by hand
# from MicroPython v1.28's py/qstr.c and py/bc.h (32-bit: 4-byte pointers,
# 2-byte hashes, 1-byte lengths, 16-byte GC blocks). No VM needed.
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools", "bench"))

import frozen_qstrs as fq  # noqa: E402

SOURCE = '''import zq_machine_room
ZQ_LIMIT = 9
zq_label = "spin-left"
zq_mid = "fifteen chars!!"
zq_long = "thirty characters of constant"
zq_raw = b"\\x01\\x02"
zq_pair = (1, b"xy")


def zq_spin(zq_speed, zq_direction=1):
    return print(zq_speed)
'''


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    # A package-shaped tree, as vm.compile_tree builds it (-s: the frozen name).
    import mpy_cross

    mpy_cross.fix_perms()
    tree = tmp_path_factory.mktemp("tree")
    (tree / "demo").mkdir()
    src = tree / "demo" / "spin.py"
    src.write_text(SOURCE)
    subprocess.run([mpy_cross.mpy_cross, "-s", "demo/spin.py", "-o", str(tree / "demo" / "spin.mpy"), str(src)],
                   check=True)
    src.unlink()
    return str(tree)


def test_reads_the_qstr_table_mpy_cross_wrote(compiled):
    mpys = fq.tree_mpys(compiled)
    assert list(mpys) == ["demo/spin.py"]
    m = mpys["demo/spin.py"]
    # qstr 0 is the source name; then every global, import, function and
    # argument name, and the short string literal (the parser interns
    # literals of up to 10 bytes); "print" and "<module>" are in the
    # firmware's static list, written as an index
    assert m["names"][0] == "demo/spin.py"
    assert set(m["names"]) == {"demo/spin.py", "zq_machine_room", "ZQ_LIMIT", "zq_label", "spin-left", "zq_mid",
                               "zq_long", "zq_raw", "zq_pair", "zq_spin", "zq_speed", "zq_direction"}
    assert len(m["static"]) >= 2 and m["n_qstr"] == len(m["names"]) + len(m["static"])
    objects = m["objects"]
    assert m["n_obj"] == len(objects)
    assert (fq._OBJ_STR, "fifteen chars!!") in objects
    assert (fq._OBJ_STR, "thirty characters of constant") in objects
    assert (fq._OBJ_BYTES, b"\x01\x02") in objects
    (pair,) = [v for k, v in objects if k == fq._OBJ_TUPLE]
    assert (fq._OBJ_BYTES, b"xy") in pair and len(pair) == 2


def test_frozen_names_are_mpy_tools_pool(compiled):
    # the qstr table plus str constants shorter than 25 characters
    names = fq.frozen_names(fq.tree_mpys(compiled))
    assert "zq_spin" in names and "demo/spin.py" in names and "fifteen chars!!" in names
    assert "thirty characters of constant" not in names


def test_rejects_what_is_not_a_bytecode_mpy():
    with pytest.raises(ValueError):
        fq.read_mpy(b"M\x05\x00\x1f\x00\x00")
    with pytest.raises(ValueError):
        fq.read_mpy(b"M\x06\x40\x1f\x00\x00")  # architecture flags: native code


def test_pool_model_worked_by_hand():
    # pools of 20, 40, 80, ... entries; each a 24-byte header and 7 bytes an
    # entry, rounded up to 16-byte blocks: 164 -> 176, 304 -> 304, 584 -> 592
    assert fq.pool_bytes(0) == 0
    assert fq.pool_bytes(1) == fq.pool_bytes(20) == 176
    assert fq.pool_bytes(21) == fq.pool_bytes(60) == 176 + 304
    assert fq.pool_bytes(61) == 176 + 304 + 592
    # 432 names: 5 pools (room for 620), + 1144 -> 1152 and 2264 -> 2272;
    # the VM's qstr_info read n_pool=5, 4496 bytes beside the data for 432
    assert fq.pools(432) == [20, 40, 80, 160, 320]
    assert fq.pool_bytes(432) == 4496


def test_chunk_model_worked_by_hand():
    assert fq.chunk_bytes([]) == 0
    assert fq.chunk_bytes([3]) == 128              # a first chunk is 128 bytes
    assert fq.chunk_bytes([9] * 30) == 304         # 300 bytes, grown in place
    assert fq.chunk_bytes([200]) == 208            # longer than a chunk: its own size


def test_tables_and_constants_worked_by_hand():
    # 13 qstrs = 26 bytes = 7 words, + 3 object words = 40 -> 48; a bytes
    # object 16; the tuple (8 + 2 words = 16) and the bytes inside it 16;
    # str constants stay counted
    m = {"n_qstr": 13, "n_obj": 3, "objects": [(fq._OBJ_BYTES, b"ab"), (fq._OBJ_STR, "counted"),
                                               (fq._OBJ_TUPLE, [(7, b"1"), (fq._OBJ_BYTES, b"xy")])]}
    assert fq.held_bytes(m) == 48 + 16 + 16 + 16
    assert fq.held_bytes({"n_qstr": 0, "n_obj": 1, "objects": [(fq._OBJ_BYTES, b"")]}) == 16  # b"" is static


def _dump(tag, names, pool_bytes):
    # as the VM prints it: the C printer sends "\n" as "\r\n"
    data = sum(len(q.encode()) + 1 for q in names)
    out = ["QSTRS " + tag, "qstr pool: n_pool=1, n_qstr=%d, n_str_data_bytes=%d, n_total_bytes=%d\r"
           % (len(names), data, data + pool_bytes)]
    for q in names:
        out += ("Q(%s)\r" % q.replace("\n", "\r\n")).split("\n")
    return out + ["QSTRS end"]


def test_parses_a_dump_with_line_breaks_in_names():
    names = ["zq_one", "two\nlines", "cr\r", "\x0b"]
    dumps = fq.parse_dumps(["BENCH {}"] + _dump("before", names, 176) + ["qstr pool: n_pool=9, n_qstr=1"])
    assert list(dumps) == ["before"]
    assert dumps["before"]["names"] == names
    assert dumps["before"]["n_qstr"] == 4 and dumps["before"]["n_total_bytes"] - dumps["before"]["n_str_data_bytes"] == 176


def test_a_dump_that_does_not_add_up_is_refused():
    lines = _dump("x", ["a", "b"], 176)
    with pytest.raises(ValueError):
        fq.parse_dumps([line for line in lines if line != "Q(b)\r"])
    with pytest.raises(ValueError):
        fq.parse_dumps(lines[:-1])


def test_phase_subtracts_what_a_frozen_build_keeps_in_flash(compiled):
    mpys = fq.tree_mpys(compiled)
    static = fq.frozen_names(mpys)
    m = mpys["demo/spin.py"]
    before = fq.parse_dumps(_dump("b", ["boot_a", "boot_b"], 176))["b"]
    # the import: its names (data in the image, not RAM), the path the import
    # interned as __file__ (RAM; a frozen build's is its frozen name) and a
    # package name built at import (RAM, and still so when frozen)
    new = ["zq_spin", "zq_speed", "/rom/demo/spin.mpy", "demo.spin_part"]
    after = fq.parse_dumps(_dump("a", ["boot_a", "boot_b"] + new, 176))["a"]
    p = fq.phase(before, after, [], ["/rom/demo/spin.mpy"], mpys, static)
    assert p["new"] == 4 and p["stay"] == ["demo.spin_part"]
    assert p["romfs_names"] == 0 + (18 + 1) + (14 + 1)   # the pool did not grow
    assert p["held"] == fq.held_bytes(m)
    assert p["frozen_names"] == 128                        # 2 + 1 names, one pool; a fresh chunk
    assert fq.frozen_figure(10000, p) == 10000 - 34 - fq.held_bytes(m) + 128
    got = fq.kinds(p["stay"] + ["\x01", "simulator.flash", "SIM_ONLY", "odd name"], {"simulator.flash", "SIM_ONLY"})
    assert [len(v) for v in got.values()] == [1, 1, 2, 1] and got["other"] == ["odd name"]


def test_phase_refuses_a_pool_model_the_vm_contradicts(compiled):
    mpys = fq.tree_mpys(compiled)
    d = fq.parse_dumps(_dump("b", ["boot_a"], 160))["b"]
    with pytest.raises(RuntimeError):
        fq.phase(d, d, [], [], mpys, set())
