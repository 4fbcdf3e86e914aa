# Property tests of the ST3215 codec (CPython, hypothesis): build -> parse round
# trips, and random, truncated or corrupted replies never crash the parser nor
# yield a wrong value.
from hypothesis import given, settings
from hypothesis import strategies as s

from esp32motor.st3215 import api as p
from simulator.stbus_model import packet  # an independent status-packet builder

ids = s.integers(0, p.MAX_ID)
params = s.binary(max_size=40)


def frame(buf, n):
    # (id, inst, params) of an instruction packet, checking LEN and checksum
    assert buf[0] == buf[1] == 0xFF
    assert buf[3] == n - 4
    assert p.checksum(buf, 2, n - 1) == buf[n - 1]
    return buf[2], buf[4], bytes(buf[5:n - 1])


def parse(raw, sid=-1, nparams=-1):
    st = p.Status()
    r = p.parse_status(raw, len(raw), sid, nparams, st)
    if r < 0:
        return r
    return st[1], st[2], bytes(raw[st[3]:st[3] + st[4]])


@given(ids, s.integers(0, 255), params)
def test_status_round_trip(sid, err, data):
    raw = packet(sid, err, data)
    assert parse(raw, sid, len(data)) == (sid, err, data)
    assert parse(raw) == (sid, err, data)


@given(ids, s.integers(0, 255), s.integers(1, 200))
def test_read_and_write_round_trip(sid, addr, count):
    buf = bytearray(p.MAX_PACKET)
    assert frame(buf, p.build_read(buf, sid, addr, count)) == (sid, p.READ, bytes((addr, count)))
    data = bytes(range(count % 50))
    assert frame(buf, p.build_write(buf, sid, addr, data)) == (sid, p.WRITE, bytes((addr,)) + data)
    assert frame(buf, p.build_reg_write(buf, sid, addr, data)) == (sid, p.REG_WRITE, bytes((addr,)) + data)


@given(s.lists(s.tuples(ids, s.integers(-32767, 32767), s.integers(-32767, 32767), s.integers(0, 254)),
               min_size=1, max_size=31))
def test_sync_move_round_trip(moves):
    buf = bytearray(p.MAX_PACKET)
    sid, inst, prm = frame(buf, p.build_sync_move(buf, moves))
    assert (sid, inst, prm[0], prm[1]) == (p.BROADCAST, p.SYNC_WRITE, p.ACC, p.MOVE_LEN)
    rows = prm[2:]
    assert len(rows) == len(moves) * 8
    for k, (i, pos, speed, acc) in enumerate(moves):
        r = rows[8 * k:8 * k + 8]
        assert r[0] == i and r[1] == acc and r[4:6] == b"\0\0"
        assert p.sm_decode(p.get_u16(r, 2), 15) == pos
        assert p.sm_decode(p.get_u16(r, 6), 15) == speed


@given(s.lists(ids, min_size=1, max_size=40, unique=True), s.integers(1, 20), s.data())
def test_sync_read_round_trip(id_list, dlen, data):
    buf = bytearray(p.MAX_PACKET)
    sid, inst, prm = frame(buf, p.build_sync_read(buf, 56, dlen, id_list))
    assert (sid, inst, prm) == (p.BROADCAST, p.SYNC_READ, bytes([56, dlen] + id_list))
    answering = [i for i in id_list if data.draw(s.booleans())]
    payload = {i: data.draw(s.binary(min_size=dlen, max_size=dlen)) for i in answering}
    raw = b"".join(packet(i, 0, payload[i]) for i in answering)
    got = p.parse_sync_read(raw, len(raw), id_list, dlen)
    for i, r in zip(id_list, got):
        if i in payload:
            assert r is not None and raw[r[1]:r[1] + dlen] == payload[i]
        else:
            assert r is None


@given(s.integers(1, 15), s.data())
def test_sign_magnitude_round_trip(bit, data):
    v = data.draw(s.integers(-(1 << bit) + 1, (1 << bit) - 1))
    raw = p.sm_encode(v, bit)
    assert 0 <= raw < 1 << (bit + 1)
    assert p.sm_decode(raw, bit) == v


@settings(max_examples=500)
@given(s.binary(max_size=80), s.integers(-1, 253), s.integers(-1, 20))
def test_random_bytes_never_crash(raw, sid, nparams):
    st = p.Status()
    r = p.parse_status(raw, len(raw), sid, nparams, st)
    if r < 0:
        assert r in (p.E_NONE, p.E_LENGTH, p.E_INCOMPLETE, p.E_ID, p.E_CHECKSUM)
        return
    # whatever it accepted is a whole, valid packet meeting the expectations
    assert raw[st[0]] == raw[st[0] + 1] == 0xFF
    assert r == st[0] + 4 + raw[st[0] + 3] <= len(raw)
    assert p.checksum(raw, st[0] + 2, r - 1) == raw[r - 1]
    assert sid < 0 or st[1] == sid
    assert nparams < 0 or st[4] == nparams


_reply = s.tuples(ids, s.integers(0, 255), params)


@settings(max_examples=500)
@given(_reply, s.data())
def test_corrupted_or_truncated_reply_never_yields_a_wrong_value(reply, data):
    sid, err, prm = reply
    raw = bytearray(packet(sid, err, prm))
    how = data.draw(s.sampled_from(["flip", "truncate", "noise"]))
    if how == "flip":
        i = data.draw(s.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(s.integers(1, 255))
    elif how == "truncate":
        raw = raw[:data.draw(s.integers(0, len(raw) - 1))]
    else:  # noise without 0xFF around the packet: it must still be found intact
        pre = data.draw(s.binary(max_size=10).filter(lambda b: 0xFF not in b))
        raw = bytearray(pre) + raw + bytearray(data.draw(s.binary(max_size=10)))
    got = parse(bytes(raw), sid, len(prm))
    if how == "noise":
        assert got == (sid, err, prm)
    else:
        assert isinstance(got, int) and got < 0, got


@settings(max_examples=300)
@given(s.lists(s.binary(max_size=40), max_size=6))
def test_virtual_bus_survives_any_input(chunks):
    # stbus_sim.py feeds whatever a client sends: it must never raise.
    from simulator.stbus_model import VirtualBus

    bus = VirtualBus((1, 2, 3))
    for c in chunks:
        out = bus.feed(c)
        assert isinstance(out, bytes)
        pos = 0
        while pos < len(out):  # only well-formed status packets come back
            st = p.Status()
            r = p.parse_status(out, len(out), -1, -1, st, pos)
            assert r > 0 and st[0] == pos
            pos = r
