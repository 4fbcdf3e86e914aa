# The Python codec is the C core's twin: for random inputs both build the same
# bytes and parse to the same result (code, id, error, params). The C core is
# built as a shared library by tests/c/c.mk (see test_stbus_core_c.py).
import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as s

from esp32motor.st3215 import api as p
from simulator.stbus_model import packet
from test_stbus_core_c import BUILD, Core, make


@pytest.fixture(scope="module")
def c():
    r = make("c-lib")
    assert r.returncode == 0, r.stdout + r.stderr
    return Core(os.path.join(BUILD, "libstbus_core.so"))


def py_build(fn, *args):
    buf = bytearray(p.MAX_PACKET)
    n = fn(buf, *args)
    return bytes(buf[:n]) if n >= 0 else n


def py_parse(raw, sid, nparams):
    st = p.Status()
    r = p.parse_status(raw, len(raw), sid, nparams, st)
    if r < 0:
        return r
    return st[1], st[2], bytes(raw[st[3]:st[3] + st[4]]), st[0], r


u8 = s.integers(0, 255)
maybe_id = s.integers(-1, 255)


@settings(max_examples=300, deadline=None)
@given(u8, u8, u8, s.binary(max_size=20))
def test_builders_agree(c, sid, addr, n, data):
    assert py_build(p.build_ping, sid) == c.ping(sid)
    assert py_build(p.build_read, sid, addr, n) == c.read(sid, addr, n)
    assert py_build(p.build_write, sid, addr, data) == c.write(sid, addr, data)
    assert py_build(p.build_reg_write, sid, addr, data) == c.reg_write(sid, addr, data)
    assert py_build(p.build_action, sid) == c.action(sid)


@settings(max_examples=300, deadline=None)
@given(u8, s.integers(-70000, 70000), s.integers(-70000, 70000), u8)
def test_moves_agree_with_clamping(c, sid, pos, speed, acc):
    assert py_build(p.build_move, sid, pos, speed, acc) == c.move(sid, pos, speed, acc)
    for bit in (10, 11, 15):
        assert p.sm_encode(pos, bit) == c.sm_encode(pos, bit)
        assert p.sm_decode(pos & 0xFFFF, bit) == c.sm_decode(pos & 0xFFFF, bit)


@settings(max_examples=200, deadline=None)
@given(u8, s.integers(0, 12), s.lists(u8, max_size=40), s.data())
def test_sync_packets_agree(c, addr, dlen, ids, data):
    rows = data.draw(s.binary(min_size=len(ids) * dlen, max_size=len(ids) * dlen))
    assert py_build(p.build_sync_write, addr, dlen, ids, rows) == c.sync_write(addr, dlen, ids, rows)
    assert py_build(p.build_sync_read, addr, dlen, ids) == c.sync_read(addr, dlen, ids)


def _mangle(data, raw):
    how = data.draw(s.sampled_from(["raw", "flip", "cut", "join"]))
    if how == "flip" and raw:
        b = bytearray(raw)
        b[data.draw(s.integers(0, len(b) - 1))] ^= data.draw(s.integers(1, 255))
        return bytes(b)
    if how == "cut":
        return raw[:data.draw(s.integers(0, len(raw)))]
    if how == "join":
        return data.draw(s.binary(max_size=6)) + raw + data.draw(s.binary(max_size=6))
    return raw


@settings(max_examples=600, deadline=None)
@given(s.integers(0, 255), u8, s.binary(max_size=12), maybe_id, s.integers(-1, 14), s.data())
def test_parsers_agree_on_good_bad_and_random_replies(c, sid, err, prm, want_id, want_n, data):
    raw = _mangle(data, packet(sid, err, prm) if data.draw(s.booleans()) else data.draw(s.binary(max_size=30)))
    assert py_parse(raw, want_id, want_n) == c.parse(raw, want_id, want_n)


@settings(max_examples=200, deadline=None)
@given(s.lists(s.integers(0, 253), min_size=1, max_size=8), s.integers(0, 6), s.data())
def test_sync_read_parsers_agree(c, ids, dlen, data):
    parts = []
    for i in ids + data.draw(s.lists(s.integers(0, 253), max_size=2)):
        if data.draw(s.booleans()):
            parts.append(packet(i, data.draw(u8), data.draw(s.binary(min_size=dlen, max_size=dlen))))
    raw = _mangle(data, b"".join(parts))
    got = p.parse_sync_read(raw, len(raw), ids, dlen)
    py = [None if r is None else (r[0], bytes(raw[r[1]:r[1] + dlen])) for r in got]
    assert py == c.parse_sync_read(raw, ids, dlen)
