# The driver's everyday operations (ping, state, moves, torque, the mode check)
# and the builders only they use, loaded with the first such st verb through
# the Driver's (and the codec's) forwarding stubs. The boot scan and the
# telemetry never need them; the setup operations are in admin.py.
import asyncio

from ..compat import const
from . import protocol as p
from .driver import decode_state

_BROADCAST = const(0xFE)
_MAX_ID = const(0xFD)
_MAX_PARAMS = const(253)      # LEN byte = params + 2
_WRITE = const(0x03)
_SYNC_WRITE = const(0x83)
_E_ARG = const(-1)
_ACC = const(41)              # WritePosEx starts here: acc, pos, time, speed
_MOVE_LEN = const(7)
_MODE = const(33)
_TORQUE = const(40)
_STATE_ADDR = const(56)       # present position .. present current (56..70)
_STATE_LEN = const(15)


# --- codec (protocol's rules: each returns the packet length or an E_* code) ---
def sm_encode(value, bit=15):
    # Sign-magnitude as the C++ SDK: |value| clamped below the sign bit.
    mag = min(abs(value), (1 << bit) - 1)
    return mag | 1 << bit if value < 0 and mag else mag


def move_payload(buf, off, pos, speed, acc):
    # acc, position, goal time (unused: speed rules), speed; words little-endian
    pos = sm_encode(pos)
    speed = sm_encode(speed)
    buf[off] = acc & 0xFF
    buf[off + 1] = pos & 0xFF
    buf[off + 2] = pos >> 8
    buf[off + 3] = 0
    buf[off + 4] = 0
    buf[off + 5] = speed & 0xFF
    buf[off + 6] = speed >> 8


def build_move(buf, sid, pos, speed, acc, inst=_WRITE):
    # The SDK's WritePosEx (inst=REG_WRITE: RegWritePosEx).
    n = p.begin(buf, sid, inst, _MOVE_LEN + 1)
    if n > 0:
        buf[5] = _ACC
        move_payload(buf, 6, pos, speed, acc)
    return p.finish(buf, n)


def build_sync_move(buf, moves):
    # One SYNC_WRITE of WritePosEx rows; moves: [(id, pos, speed, acc), ...].
    k = len(moves)
    if k == 0 or k > (_MAX_PARAMS - 2) // (_MOVE_LEN + 1):
        return _E_ARG
    n = p.begin(buf, _BROADCAST, _SYNC_WRITE, 2 + k * (_MOVE_LEN + 1))
    if n < 0:
        return n
    buf[5] = _ACC
    buf[6] = _MOVE_LEN
    w = 7
    for sid, pos, speed, acc in moves:
        if sid < 0 or sid > _MAX_ID:
            return _E_ARG
        buf[w] = sid
        move_payload(buf, w + 1, pos, speed, acc)
        w += _MOVE_LEN + 1
    return p.finish(buf, n)


def build_write_u8(buf, sid, addr, value):
    # One-byte WRITE without a data object (torque, lock, id, mode).
    n = p.begin(buf, sid, _WRITE, 2)
    if n > 0:
        buf[5] = addr
        buf[6] = value & 0xFF
    return p.finish(buf, n)


def build_sync_write(buf, addr, dlen, ids, data):
    # data: len(ids) rows of dlen bytes, row k for ids[k].
    k = len(ids)
    if k == 0 or dlen == 0 or k > (_MAX_PARAMS - 2) // (dlen + 1) or len(data) != k * dlen:
        return _E_ARG
    n = p.begin(buf, _BROADCAST, _SYNC_WRITE, 2 + k * (dlen + 1))
    if n < 0:
        return n
    buf[5] = addr
    buf[6] = dlen
    w = 7
    for j in range(k):
        if ids[j] < 0 or ids[j] > _MAX_ID:
            return _E_ARG
        buf[w] = ids[j]
        w += 1
        for i in range(dlen):
            buf[w] = data[j * dlen + i]
            w += 1
    return p.finish(buf, n)


# --- driver operations (drv: the Driver, whose stubs call these) ---------------
def ping(drv, sid):
    return drv.ack(drv.codec.build_ping, sid)


def move(drv, sid, pos, speed, acc):
    return drv.ack(drv.codec.build_move, sid, pos, speed, acc)


def torque(drv, sid, on):
    return drv.ack(drv.codec.build_write_u8, sid, _TORQUE, 1 if on else 0)


async def move_many(drv, moves):
    # moves: [(id, pos, speed, acc), ...] in one SYNC_WRITE: they start together.
    async with drv.lock:
        await asyncio.sleep(0)
        await drv.exchange(drv.codec.build_sync_move(drv.tx, moves))


async def torque_many(drv, ids, on):
    async with drv.lock:
        v = 1 if on else 0
        await asyncio.sleep(0)
        await drv.exchange(drv.codec.build_sync_write(drv.tx, _TORQUE, 1, ids, bytes([v] * len(ids))))


async def state(drv, sid):
    async with drv.lock:
        o = await drv.request(sid, drv.codec.build_read(drv.tx, sid, _STATE_ADDR, _STATE_LEN), _STATE_LEN)
        d = decode_state(drv.rx, o, drv.status[2])
        d["position_raw"] = p.get_u16(drv.rx, o)
        d["load_raw"] = p.get_u16(drv.rx, o + 4)
        return d


async def mode(drv, sid):
    # The MODE register, from the cache (scans fill it) or read now.
    if sid not in drv.modes:
        drv.modes[sid] = (await drv.read(sid, _MODE, 1))[1][0]
    return drv.modes[sid]
