"""The stbus C codec (firmware/cmodules/stbus/stbus_core.c) driven through ctypes:
the golden ST3215 vectors byte for byte, and property checks with hypothesis."""
import ctypes
import os
import re
import subprocess

import pytest
from hypothesis import given, settings, strategies as st

import gen_stbus_vectors as gv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUILD = os.path.join(ROOT, "build", "c")
VECTORS = gv.load(os.path.join(ROOT, "tests", "data", "st3215_vectors.json"))

E_ARG, E_SPACE, E_NONE, E_LENGTH, E_INCOMPLETE, E_ID, E_CHECKSUM = range(-1, -8, -1)


def make(*targets, **variables):
    cmd = ["make", "--no-print-directory", "-f", "tests/c/c.mk"] + list(targets)
    cmd += ["%s=%s" % kv for kv in variables.items()]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)


class Status(ctypes.Structure):
    _fields_ = [("start", ctypes.c_size_t), ("params", ctypes.POINTER(ctypes.c_uint8)),
                ("id", ctypes.c_uint8), ("error", ctypes.c_uint8), ("n_params", ctypes.c_uint8)]


class Core:
    """Thin Python face of stbus_core; builders return bytes or the negative code."""

    def __init__(self, path):
        self.lib = lib = ctypes.CDLL(path)
        u8, sz, p8, i32 = ctypes.c_uint8, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_int32
        sigs = {
            "stbus_checksum": ([p8, sz], u8),
            "stbus_build": ([p8, sz, u8, u8, p8, sz], ctypes.c_int),
            "stbus_build_ping": ([p8, sz, u8], ctypes.c_int),
            "stbus_build_read": ([p8, sz, u8, u8, u8], ctypes.c_int),
            "stbus_build_write": ([p8, sz, u8, u8, p8, sz], ctypes.c_int),
            "stbus_build_reg_write": ([p8, sz, u8, u8, p8, sz], ctypes.c_int),
            "stbus_build_action": ([p8, sz, u8], ctypes.c_int),
            "stbus_build_sync_write": ([p8, sz, u8, u8, p8, sz, p8], ctypes.c_int),
            "stbus_build_sync_read": ([p8, sz, u8, u8, p8, sz], ctypes.c_int),
            "stbus_sm_encode": ([i32, ctypes.c_uint], ctypes.c_uint16),
            "stbus_sm_decode": ([ctypes.c_uint16, ctypes.c_uint], i32),
            "stbus_move_payload": ([p8, i32, i32, u8], None),
            "stbus_build_move": ([p8, sz, u8, i32, i32, u8], ctypes.c_int),
            "stbus_parse_status": ([ctypes.c_void_p, sz, ctypes.c_int, ctypes.c_int,
                                    ctypes.POINTER(Status)], ctypes.c_int),
            "stbus_parse_sync_read": ([ctypes.c_void_p, sz, p8, sz, u8, p8, p8, p8], ctypes.c_int),
        }
        for name, (args, res) in sigs.items():
            fn = getattr(lib, name)
            fn.argtypes, fn.restype = args, res

    def _out(self, fn, cap, *args):
        out = ctypes.create_string_buffer(cap)
        n = fn(out, cap, *args)
        return out.raw[:n] if n >= 0 else n

    def checksum(self, b):
        return self.lib.stbus_checksum(bytes(b), len(b))

    def build(self, id, inst, params, cap=300):
        return self._out(self.lib.stbus_build, cap, id, inst, bytes(params), len(params))

    def ping(self, id, cap=300):
        return self._out(self.lib.stbus_build_ping, cap, id)

    def read(self, id, addr, n, cap=300):
        return self._out(self.lib.stbus_build_read, cap, id, addr, n)

    def write(self, id, addr, data, cap=300):
        return self._out(self.lib.stbus_build_write, cap, id, addr, bytes(data), len(data))

    def reg_write(self, id, addr, data, cap=300):
        return self._out(self.lib.stbus_build_reg_write, cap, id, addr, bytes(data), len(data))

    def action(self, id=0xFE, cap=300):
        return self._out(self.lib.stbus_build_action, cap, id)

    def sync_write(self, addr, dlen, ids, data, cap=300):
        return self._out(self.lib.stbus_build_sync_write, cap, addr, dlen, bytes(ids), len(ids), bytes(data))

    def sync_read(self, addr, dlen, ids, cap=300):
        return self._out(self.lib.stbus_build_sync_read, cap, addr, dlen, bytes(ids), len(ids))

    def move(self, id, pos, speed, acc, cap=300):
        return self._out(self.lib.stbus_build_move, cap, id, pos, speed, acc)

    def move_payload(self, pos, speed, acc):
        out = ctypes.create_string_buffer(7)
        self.lib.stbus_move_payload(out, pos, speed, acc)
        return out.raw

    def sm_encode(self, v, bit=15):
        return self.lib.stbus_sm_encode(v, bit)

    def sm_decode(self, raw, bit=15):
        return self.lib.stbus_sm_decode(raw, bit)

    def parse(self, buf, id=-1, nparams=-1):
        """(id, error, params, start, end) or the negative reason. The buffer is an exact
        copy, so the returned params pointer is checked to point into it."""
        buf = bytes(buf)
        arr = (ctypes.c_uint8 * max(len(buf), 1)).from_buffer_copy(buf or b"\0")
        s = Status()
        r = self.lib.stbus_parse_status(arr, len(buf), id, nparams, ctypes.byref(s))
        if r < 0:
            return r
        offset = ctypes.addressof(s.params.contents) - ctypes.addressof(arr)
        assert offset == s.start + 5
        return s.id, s.error, buf[offset:offset + s.n_params], s.start, r

    def parse_all(self, buf, id=-1, nparams=-1):
        got, off = [], 0
        while True:
            r = self.parse(buf[off:], id, nparams)
            if isinstance(r, int):
                return got, r
            got.append(r[:3])
            off += r[4]

    def parse_sync_read(self, buf, ids, dlen):
        """List aligned with ids: (error, data) or None."""
        buf, n = bytes(buf), len(ids)
        data, err, found = (ctypes.create_string_buffer(max(n * dlen, 1)),
                            ctypes.create_string_buffer(max(n, 1)), ctypes.create_string_buffer(max(n, 1)))
        count = self.lib.stbus_parse_sync_read(buf, len(buf), bytes(ids), n, dlen, data, err, found)
        out = [(err.raw[k], data.raw[k * dlen:(k + 1) * dlen]) if found.raw[k] else None for k in range(n)]
        assert count == sum(x is not None for x in out)
        return out


@pytest.fixture(scope="module")
def core():
    r = make("c-lib")
    assert r.returncode == 0, r.stdout + r.stderr
    return Core(os.path.join(BUILD, "libstbus_core.so"))


# ---- an independent reference encoder, for the properties ----

def ref_packet(id, inst, params):
    body = bytes([id, len(params) + 2, inst]) + bytes(params)
    return b"\xff\xff" + body + bytes([~sum(body) & 0xFF])


def ref_sm(v, bit=15):
    mag = min(abs(v), (1 << bit) - 1)
    return mag | (1 << bit) if v < 0 and mag else mag


def ref_move(pos, speed, acc):
    return bytes([acc]) + ref_sm(pos).to_bytes(2, "little") + b"\0\0" + ref_sm(speed).to_bytes(2, "little")


# ---- golden vectors ----

TX = gv.tx_cases(VECTORS)
RX = gv.rx_cases(VECTORS)


@pytest.mark.parametrize("c", TX, ids=[c["name"] for c in TX])
def test_tx_vector_rebuilt_from_decoded_fields(core, c):
    p, want = c["params"], c["golden"]
    assert core.build(c["id"], c["inst"], p) == want
    assert core.build(c["id"], c["inst"], p, cap=len(want)) == want
    assert core.build(c["id"], c["inst"], p, cap=len(want) - 1) == E_SPACE
    kind = c["kind"]
    if kind == "ping":
        assert core.ping(c["id"]) == want
    elif kind == "read":
        assert core.read(c["id"], p[0], p[1]) == want
    elif kind == "write":
        assert core.write(c["id"], p[0], p[1:]) == want
    elif kind == "reg_write":
        assert core.reg_write(c["id"], p[0], p[1:]) == want
    elif kind == "action":
        assert core.action(c["id"]) == want
    elif kind == "sync_write":
        s = c["sync"]
        assert core.sync_write(s["addr"], s["len"], s["ids"], s["data"]) == want
        rows = b"".join(core.move_payload(*m) for m in s["moves"])
        assert core.sync_write(s["addr"], s["len"], s["ids"], rows) == want
    elif kind == "sync_read":
        s = c["sync"]
        assert core.sync_read(s["addr"], s["len"], s["ids"]) == want
    else:
        pytest.fail("unknown instruction %r" % kind)
    if c["move"]:
        pos, speed, acc = c["move"]
        payload = core.move_payload(pos, speed, acc)
        assert payload == p[1:]
        if kind == "write":
            assert core.move(c["id"], pos, speed, acc) == want
        else:
            assert core.reg_write(c["id"], 41, payload) == want


@pytest.mark.parametrize("c", RX, ids=[c["name"] for c in RX])
def test_rx_vector_parsed_to_decoded_fields(core, c):
    if c["sync"]:
        s = c["sync"]
        got = core.parse_sync_read(c["buf"], s["ids"], s["len"])
        want = {rid: (err, params) for rid, err, params in c["replies"]}
        assert got == [want.get(i) for i in s["ids"]]
        return
    got, reason = core.parse_all(c["buf"], c["expect_id"], c["expect_params"])
    assert got == c["replies"]
    if c["fail"]:
        assert reason == {"CHECKSUM": E_CHECKSUM, "NONE": E_NONE}[c["fail"]]


def test_all_vectors_are_covered():
    assert len(TX) == 27 and len(RX) == 22


def test_resync_after_garbage(core):
    assert core.parse(bytes.fromhex("00 FF FF FF 01 04 00 00 08 F2"), 1, 2) == (1, 0, b"\x00\x08", 2, 10)


def test_bad_checksum_rejected(core):
    assert core.parse(bytes.fromhex("FF FF 01 04 00 00 08 0D"), 1, 2) == E_CHECKSUM
    assert core.parse(bytes.fromhex("FF FF 01 04 00 00 08 0D")) == E_CHECKSUM


def test_timeout_is_no_packet(core):
    assert core.parse(b"", 1, 2) == E_NONE
    assert core.parse(b"\x00\x12\xff", 1, 2) == E_NONE


def test_wrong_id_rejected_and_skipped(core):
    two = bytes.fromhex("FF FF 02 04 00 E8 03 0E FF FF 01 04 00 00 08 F2")
    assert core.parse(two[:8], 1, 2) == E_ID
    assert core.parse(two, 1, 2) == (1, 0, b"\x00\x08", 8, 16)


def test_sync_read_missing_servo_is_absent(core):
    one = bytes.fromhex("FF FF 01 04 00 00 08 F2")
    assert core.parse_sync_read(one, [1, 2], 2) == [(0, b"\x00\x08"), None]
    only2 = bytes.fromhex("FF FF 02 04 00 E8 03 0E")
    assert core.parse_sync_read(only2, [1, 2, 3], 2) == [None, (0, b"\xe8\x03"), None]
    # list order: a reply for an id earlier in the list than one already seen is stray
    assert core.parse_sync_read(only2 + one, [1, 2], 2) == [None, (0, b"\xe8\x03")]


def test_id_change_sequence(core):
    v = next(v for v in VECTORS if v["name"] == "id_change_1_to_7")
    built = [core.write(1, 55, [0]), core.write(1, 5, [7]), core.write(7, 55, [1])]
    assert built == [bytes.fromhex(h) for h in v["tx"]]


def test_negative_values(core):
    assert core.move(1, -100, 1000, 50) == bytes.fromhex("FF FF 01 0A 03 29 32 64 80 00 00 E8 03 C7")
    assert core.write(1, 42, core.sm_encode(-100).to_bytes(2, "little")) == bytes.fromhex("FF FF 01 05 03 2A 64 80 E8")
    assert core.sm_encode(-100) == 0x8064 and core.sm_decode(0x8064) == -100
    _, _, p, _, _ = core.parse(bytes.fromhex("FF FF 01 04 00 64 80 16"), 1, 2)
    assert core.sm_decode(int.from_bytes(p, "little")) == -100
    _, _, p, _, _ = core.parse(bytes.fromhex("FF FF 01 06 00 DC 05 2C 81 6A"), 1, 4)
    assert core.sm_decode(int.from_bytes(p[:2], "little")) == 1500
    assert core.sm_decode(int.from_bytes(p[2:], "little")) == -300
    _, _, p, _, _ = core.parse(bytes.fromhex("FF FF 01 04 00 64 04 92"), 1, 2)
    assert core.sm_decode(int.from_bytes(p, "little"), 10) == -100
    assert core.sm_decode(0x0864, 11) == -100
    assert core.move(1, 0, -4095, 50)[-3:-1] == b"\xff\x8f"


def test_error_byte_reported_raw(core):
    assert core.parse(bytes.fromhex("FF FF 01 04 24 00 08 CE"), 1, 2)[1] == 0x24


def test_bad_arguments(core):
    assert core.ping(0xFF) == E_ARG
    assert core.write(1, 0, bytes(252)) == ref_packet(1, 3, bytes(253))
    assert core.write(1, 0, bytes(253)) == E_ARG
    assert core.sync_read(56, 2, [1, 0xFE]) == E_ARG
    assert core.sync_read(56, 2, []) == E_ARG
    assert core.sync_write(41, 7, list(range(1, 33)), bytes(32 * 7)) == E_ARG
    assert core.read(1, 56, 2, cap=7) == E_SPACE


def test_c_program_under_sanitizers_and_valgrind():
    r = make("c-test")
    assert r.returncode == 0, r.stdout + r.stderr
    assert re.search(r"^\d+ passed, 0 failed$", r.stdout, re.M), r.stdout


def test_benchmark_prints_rates():
    r = make("c-bench", STBUS_BENCH_SECONDS="0.02")
    assert r.returncode == 0, r.stdout + r.stderr
    rates = dict(line.split() for line in r.stdout.splitlines() if re.match(r"^\w+ \d+$", line))
    assert set(rates) == {"build_ping", "build_move", "build_sync_write_16", "parse_sync_read_16"}
    assert all(int(v) > 0 for v in rates.values())


# ---- properties ----

ids_ = st.integers(0, 0xFD)
params_ = st.binary(max_size=40)
# bytes rich in FF and in small values, so headers and plausible lengths are common
noisy = st.lists(st.sampled_from([0xFF, 0xFF, 0xFF, 0, 1, 2, 3, 4, 6]) | st.integers(0, 255),
                 max_size=120).map(bytes)


@settings(deadline=None)
@given(st.integers(0, 0xFE), st.integers(0, 255), st.binary(max_size=253))
def test_build_matches_reference(core, id, inst, params):
    assert core.build(id, inst, params) == ref_packet(id, inst, params)


@settings(deadline=None)
@given(ids_, st.integers(-70000, 70000), st.integers(-70000, 70000), st.integers(0, 255))
def test_move_matches_reference(core, id, pos, speed, acc):
    assert core.move(id, pos, speed, acc) == ref_packet(id, 3, bytes([41]) + ref_move(pos, speed, acc))


@settings(deadline=None)
@given(st.integers(0, 255), st.integers(1, 10), st.lists(ids_, min_size=1, max_size=20), st.data())
def test_sync_packets_match_reference(core, addr, dlen, ids, data):
    rows = data.draw(st.binary(min_size=dlen * len(ids), max_size=dlen * len(ids)))
    params = bytes([addr, dlen]) + b"".join(bytes([i]) + rows[k * dlen:(k + 1) * dlen] for k, i in enumerate(ids))
    want = ref_packet(0xFE, 0x83, params) if len(params) <= 253 else E_ARG
    assert core.sync_write(addr, dlen, ids, rows) == want
    assert core.sync_read(addr, dlen, ids) == ref_packet(0xFE, 0x82, bytes([addr, dlen] + ids))


@settings(deadline=None)
@given(st.integers(-(1 << 15), 1 << 15), st.sampled_from([10, 11, 15]))
def test_sign_magnitude_round_trip(core, v, bit):
    raw = core.sm_encode(v, bit)
    assert raw == ref_sm(v, bit)
    if abs(v) < (1 << bit):
        assert core.sm_decode(raw, bit) == v


@settings(max_examples=400, deadline=None)
@given(noisy, st.integers(-1, 6), st.integers(-1, 4))
def test_parse_never_yields_a_packet_that_is_not_there(core, buf, eid, enp):
    off = 0
    while True:
        r = core.parse(buf[off:], eid, enp)
        if isinstance(r, int):
            assert E_CHECKSUM <= r <= E_NONE
            break
        rid, err, params, start, end = r
        assert buf[off + start:off + end] == ref_packet(rid, err, params)
        assert eid < 0 or rid == eid
        assert enp < 0 or len(params) == enp
        off += end


@settings(deadline=None)
@given(ids_, st.integers(0, 255), params_, st.data())
def test_truncated_reply_is_incomplete(core, rid, err, params, data):
    pkt = ref_packet(rid, err, params)
    t = data.draw(st.integers(0, len(pkt) - 1))
    r = core.parse(pkt[:t], rid, len(params))
    assert r == (E_NONE if t < 2 else E_INCOMPLETE)


@settings(deadline=None)
@given(ids_, st.integers(0, 255), params_, st.data())
def test_corrupted_reply_is_rejected(core, rid, err, params, data):
    pkt = bytearray(ref_packet(rid, err, params))
    k = data.draw(st.integers(0, len(pkt) - 1))
    pkt[k] = data.draw(st.integers(0, 255).filter(lambda x: x != pkt[k]))
    assert isinstance(core.parse(bytes(pkt), rid, len(params)), int)


@settings(deadline=None)
@given(st.lists(ids_, min_size=1, max_size=16, unique=True), st.integers(1, 4), st.data())
def test_sync_read_finds_exactly_the_servos_that_answered(core, ids, dlen, data):
    answered = [i for i in ids if data.draw(st.booleans())]
    replies = {i: (data.draw(st.integers(0, 255)), data.draw(st.binary(min_size=dlen, max_size=dlen)))
               for i in answered}
    garbage = data.draw(st.binary(max_size=5).filter(lambda b: 0xFF not in b))
    buf = garbage + b"".join(ref_packet(i, *replies[i]) for i in answered)
    assert core.parse_sync_read(buf, ids, dlen) == [replies.get(i) for i in ids]
    cut = data.draw(st.integers(0, len(buf)))  # a reply cut short by the timeout
    got = core.parse_sync_read(buf[:cut], ids, dlen)
    assert all(g is None or g == replies[i] for g, i in zip(got, ids))
