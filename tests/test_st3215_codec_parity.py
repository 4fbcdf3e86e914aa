# One codec interface, two codecs: the Python codec (protocol.py) and the C
# core behind the same functions (tools/stbus_ccodec.py, the gcc-built core via
# ctypes, as the firmware's stbus.codec wraps it). Every function the driver
# calls gives the same result for random input and rebuilds / parses the golden
# vectors; the driver on either codec sends the same bytes and returns the same
# results for every operation.
import asyncio
import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as s

import gen_stbus_vectors as gv
import stbus_ccodec
from esp32motor.st3215 import api as p
from esp32motor.st3215.bus import Bus
from esp32motor.st3215.driver import Driver
from simulator.stbus_model import VirtualBus, VirtualStream, packet
from test_stbus_core_c import make
from test_st3215_twin_parity import _mangle

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VECTORS = gv.load(os.path.join(ROOT, "tests", "data", "st3215_vectors.json"))


@pytest.fixture(scope="module")
def c():
    r = make("c-lib")
    assert r.returncode == 0, r.stdout + r.stderr
    return stbus_ccodec.load()


def both(c, name, *args, cap=p.MAX_PACKET):
    # (result, packet) of the builder `name` in each codec, into equal buffers
    out = []
    for codec in (p, c):
        buf = memoryview(bytearray(b"\xa5" * cap))
        r = getattr(codec, name)(buf, *args)
        out.append((r, bytes(buf[:r]) if r > 0 else None))
    return out


ids8 = s.integers(-2, 300)
u8 = s.integers(0, 255)
big = s.integers(-80000, 80000)


@settings(max_examples=300, deadline=None)
@given(ids8, u8, u8, u8, big, big)
def test_single_builders_agree(c, sid, addr, n, value, pos, speed):
    a, b = both(c, "build_ping", sid)
    assert a == b
    assert both(c, "build_read", sid, addr, n)[0] == both(c, "build_read", sid, addr, n)[1]
    x, y = both(c, "build_write_u8", sid, addr, value)
    assert x == y
    x, y = both(c, "build_move", sid, pos, speed, value)
    assert x == y
    x, y = both(c, "build_move", sid, pos, speed, value, 0x04)  # RegWritePosEx
    assert x == y
    x, y = both(c, "build_ping", sid, cap=5)  # no room: E_SPACE in both
    assert x == y


@settings(max_examples=200, deadline=None)
@given(s.lists(s.tuples(s.integers(-1, 255), big, big, u8), max_size=34), s.integers(6, 259))
def test_sync_move_agrees(c, moves, cap):
    x, y = both(c, "build_sync_move", moves, cap=cap)
    assert x[0] == y[0]
    if x[0] > 0:
        assert x == y


@settings(max_examples=200, deadline=None)
@given(u8, s.integers(0, 12), s.lists(s.integers(0, 255), max_size=40), s.data())
def test_sync_builders_agree(c, addr, dlen, ids, data):
    rows = data.draw(s.binary(min_size=len(ids) * dlen, max_size=len(ids) * dlen))
    as_bytes = data.draw(s.booleans())  # the driver passes bytes chunks, tests lists
    ids_in = bytes(ids) if as_bytes else ids
    x, y = both(c, "build_sync_write", addr, dlen, ids_in, rows)
    assert x[0] == y[0] and (x[0] < 0 or x == y)
    x, y = both(c, "build_sync_read", addr, dlen, ids_in)
    assert x[0] == y[0] and (x[0] < 0 or x == y)


@settings(max_examples=500, deadline=None)
@given(s.integers(0, 255), u8, s.binary(max_size=12), s.integers(-1, 255), s.integers(-1, 14), s.data())
def test_parse_status_agrees(c, sid, err, prm, want_id, want_n, data):
    raw = _mangle(data, packet(sid, err, prm) * data.draw(s.integers(1, 2))
                  if data.draw(s.booleans()) else data.draw(s.binary(max_size=30)))
    buf = bytearray(raw + b"\x00" * data.draw(s.integers(0, 4)))  # n may be less than len(buf)
    start = data.draw(s.integers(0, len(raw) + 1))
    got = []
    for codec in (p, c):
        st = [9] * 5
        got.append((codec.parse_status(buf, len(raw), want_id, want_n, st, start), st))
    assert got[0] == got[1]


@settings(max_examples=300, deadline=None)
@given(s.lists(s.integers(0, 253), min_size=1, max_size=16), s.integers(0, 15), s.data())
def test_parse_sync_offsets_agrees(c, ids, dlen, data):
    parts = []
    for i in ids + data.draw(s.lists(s.integers(0, 253), max_size=2)):
        if data.draw(s.booleans()):
            parts.append(packet(i, data.draw(u8), data.draw(s.binary(min_size=dlen, max_size=dlen))))
    raw = bytearray(_mangle(data, b"".join(parts)))
    got = []
    for codec in (p, c):
        offs = [7] * 16
        got.append((codec.parse_sync_offsets(raw, len(raw), bytes(ids), dlen, offs), offs))
    assert got[0] == got[1]
    # and both say what the list-returning parser says
    want = p.parse_sync_read(raw, len(raw), ids, dlen)
    assert got[0][1][:len(ids)] == [-1 if r is None else r[1] for r in want]
    assert got[0][0] == sum(r is not None for r in want)


# --- golden vectors, through the functions the driver calls ---------------------
TX = gv.tx_cases(VECTORS)
RX = gv.rx_cases(VECTORS)


def driver_build(codec, case):
    # The vector's packet built with the codec function the driver sends it with.
    buf = bytearray(p.MAX_PACKET)
    k, prm, sid = case["kind"], case["params"], case["id"]
    if k == "ping":
        n = codec.build_ping(buf, sid)
    elif k == "read":
        n = codec.build_read(buf, sid, prm[0], prm[1])
    elif k in ("write", "reg_write") and case["move"]:
        n = codec.build_move(buf, sid, *case["move"], inst=case["inst"])
    elif k == "write" and len(prm) == 2:
        n = codec.build_write_u8(buf, sid, prm[0], prm[1])
    elif k == "sync_write" and case["sync"]["addr"] == 41:
        sy = case["sync"]
        n = codec.build_sync_move(buf, [(i,) + tuple(m) for i, m in zip(sy["ids"], sy["moves"])])
        assert n > 0
        assert bytes(buf[:n]) == case["golden"]
        n = codec.build_sync_write(buf, sy["addr"], sy["len"], bytes(sy["ids"]), sy["data"])
    elif k == "sync_read":
        sy = case["sync"]
        n = codec.build_sync_read(buf, sy["addr"], sy["len"], bytes(sy["ids"]))
    else:
        return None  # not a packet the driver sends (a 2-byte goal position, ACTION)
    return bytes(buf[:n])


@pytest.mark.parametrize("case", TX, ids=[x["name"] for x in TX])
def test_tx_vectors_through_the_interface(c, case):
    py, cc = driver_build(p, case), driver_build(c, case)
    assert py == cc
    if case["kind"] in ("ping", "read", "sync_read", "sync_write") or case["move"] or len(case["params"]) == 2:
        assert py == case["golden"]


def test_every_kind_the_driver_sends_has_a_vector():
    kinds = set()
    for case in TX:
        if driver_build(p, case) is not None:
            kinds.add("move" if case["move"] else case["kind"])
    assert {"ping", "read", "write", "move", "sync_write", "sync_read"} <= kinds


@pytest.mark.parametrize("case", RX, ids=[x["name"] for x in RX])
def test_rx_vectors_through_the_interface(c, case):
    buf = bytearray(case["buf"])
    for codec in (p, c):
        if case["sync"]:
            ids = bytes(case["sync"]["ids"])
            offs = [0] * len(ids)
            n = codec.parse_sync_offsets(buf, len(buf), ids, case["sync"]["len"], offs)
            got = [(i, buf[o - 1], bytes(buf[o:o + case["sync"]["len"]])) for i, o in zip(ids, offs) if o >= 0]
            assert n == len(got)
        else:
            st, got, at = [0] * 5, [], 0
            while True:
                r = codec.parse_status(buf, len(buf), case["expect_id"], case["expect_params"], st, at)
                if r < 0:
                    break
                got.append((st[1], st[2], bytes(buf[st[3]:st[3] + st[4]])))
                at = r
        assert got == [tuple(x) for x in case["replies"]], codec


# --- the driver on either codec -------------------------------------------------
async def _session(codec):
    vbus = VirtualBus((1, 2, 3, 4), clock=lambda: 0)
    drv = Driver(Bus(VirtualStream(vbus), timeout_us=0), log=lambda *a: None, codec=codec)
    out = [await drv.scan(1, 6)]
    out.append(await drv.ping(2))
    out.append(await drv.state(3))
    out.append(await drv.move(1, 1000, 500, 20))
    await drv.move_many([(1, 100, 1000, 50), (2, 4000, 300, 10), (4, 2048, 4095, 254)])
    await drv.torque_many([1, 2], False)
    out.append(await drv.torque(3, True))
    out.append(await drv.sync_state([1, 2, 3, 4, 5]))
    out.append(await drv.read(2, 56, 4))
    out.append(await drv.calibrate(4))
    await drv.set_mode(2, 1)
    await drv.set_id(3, 9)
    out.append(await drv.sync_state([1, 2, 9]))
    try:
        await drv.ping(7)
    except Exception as e:
        out.append(repr(e))
    return out, vbus.received, drv.stats


def test_driver_sends_and_returns_the_same_on_either_codec(c):
    py = asyncio.run(_session(p))
    cc = asyncio.run(_session(c))
    assert py[0] == cc[0]
    assert py[1] == cc[1] and len(py[1]) > 20
    assert py[2] == cc[2]
    assert py[0][-2][9]["position"] is not None  # the id change took


def test_the_app_drives_its_servos_through_the_boards_codec(c, tmp_path):
    # A board whose st_codec() is the C core (as the firmware with the C
    # module): the app's scan, telemetry and st verbs run on it.
    from esp32motor.app import App
    from simulator.board import Clock, SimBoard

    calls = []

    class Counting:
        def __getattr__(self, name):
            calls.append(name)
            return getattr(c, name)

    board = SimBoard(str(tmp_path), clock=Clock(manual=True))
    board.codec = Counting()
    app = App(board, log=lambda *a: None)

    async def go():
        task = asyncio.create_task(app.run())
        for _ in range(200):
            await asyncio.sleep(0.001)
            if len(app.state.st_telemetry) == 3:
                break
        moved = await app.commands.st_move(2, 1000)
        snap = app.commands.snapshot()
        app.stop("shutdown")
        await task
        app.shutdown()
        return moved, snap

    moved, snap = asyncio.run(go())
    assert snap["st"]["codec"] == "c" and sorted(snap["st"]["telemetry"]) == ["1", "2", "3"]
    assert moved["position"] == 1000
    assert {"build_ping", "build_read", "parse_status", "build_sync_read", "parse_sync_offsets", "build_move"} <= set(calls)
