# The rarely used half of the ST3215 package, loaded on first use: the codec's
# public names, its other builders and the control table's names (protocol.py
# serves them as its own), and the driver's setup operations (Driver.__getattr__
# takes them from Ops): torque, calibration, mode and id changes, raw register reads.
import asyncio

from ..compat import const
from ..errors import CommandError
from . import protocol as p

BROADCAST = const(0xFE)
MAX_ID = const(0xFD)         # highest id a servo answers from
MAX_PACKET = const(259)      # FF FF ID LEN + LEN bytes
_MAX_PARAMS = const(253)     # LEN byte = params + 2

PING = const(0x01)
READ = const(0x02)
WRITE = const(0x03)
REG_WRITE = const(0x04)
ACTION = const(0x05)
SYNC_READ = const(0x82)
SYNC_WRITE = const(0x83)

ACC = const(41)              # WritePosEx starts here: acc, pos, time, speed
MOVE_LEN = const(7)

# protocol's parser failures, ordered like the C core: more negative = more specific
E_ARG = const(-1)
E_SPACE = const(-2)
E_NONE = const(-3)           # no header at all (e.g. a timeout)
E_LENGTH = const(-4)         # header found, LEN impossible or not the expected one
E_INCOMPLETE = const(-5)     # a plausible packet runs past the end
E_ID = const(-6)             # a valid packet from another id
E_CHECKSUM = const(-7)

# Control table (STS3215). Words are little-endian.
_MODEL = const(3)             # 2, read-only, 777 = STS3215
ID = const(5)
_BAUD = const(6)
_RETURN_DELAY = const(7)
_MIN_ANGLE = const(9)         # 2
_MAX_ANGLE = const(11)        # 2
OFFSET = const(31)           # 2, sign bit 11
MODE = const(33)             # 0 servo (position), 1 wheel (speed)
_EEPROM_END = const(40)       # addresses below are EEPROM (need the lock at 0)
TORQUE = const(40)           # 0 / 1; 128 = take the present position as 2048
# 41 ACC
GOAL_POSITION = const(42)    # 2
_GOAL_TIME = const(44)        # 2
GOAL_SPEED = const(46)       # 2, sign bit 15 in wheel mode
_TORQUE_LIMIT = const(48)     # 2
LOCK = const(55)
PRESENT_POSITION = const(56)  # 2, sign bit 15
_PRESENT_SPEED = const(58)    # 2, sign bit 15
PRESENT_LOAD = const(60)     # 2, sign bit 10, 0.1 %
_PRESENT_VOLTAGE = const(62)  # 0.1 V
_PRESENT_TEMPERATURE = const(63)  # deg C
_MOVING = const(66)
_PRESENT_CURRENT = const(69)  # 2, sign bit 15, 6.5 mA per count
_TABLE_SIZE = const(71)       # one past the last register

MODE_SERVO = const(0)
MODE_WHEEL = const(1)
CALIBRATE = const(128)       # written to TORQUE

_STATUS = const(6)           # as driver's: a status packet without params
_NO_REPLY = const(504)


# --- codec ----------------------------------------------------------------------
def Status():
    # parse_status's output: [start, id, error, params offset, params count]
    return [0] * 5


def put_u16(buf, off, v):
    buf[off] = v & 0xFF
    buf[off + 1] = (v >> 8) & 0xFF


def build(buf, sid, inst, params=b""):
    n = p._begin(buf, sid, inst, len(params))
    if n > 0:
        for i in range(len(params)):
            buf[5 + i] = params[i]
    return p._finish(buf, n)


def build_action(buf, sid=BROADCAST):
    return build(buf, sid, ACTION)


def build_write(buf, sid, addr, data, inst=WRITE):
    if len(data) > _MAX_PARAMS - 1:
        return E_ARG
    n = p._begin(buf, sid, inst, len(data) + 1)
    if n > 0:
        buf[5] = addr
        for i in range(len(data)):
            buf[6 + i] = data[i]
    return p._finish(buf, n)


def build_reg_write(buf, sid, addr, data):
    return build_write(buf, sid, addr, data, REG_WRITE)


def build_write_u8(buf, sid, addr, value):
    # One-byte WRITE without a data object (torque, lock, id, mode).
    n = p._begin(buf, sid, WRITE, 2)
    if n > 0:
        buf[5] = addr
        buf[6] = value & 0xFF
    return p._finish(buf, n)


def build_sync_write(buf, addr, dlen, ids, data):
    # data: len(ids) rows of dlen bytes, row k for ids[k].
    k = len(ids)
    if k == 0 or dlen == 0 or k > (_MAX_PARAMS - 2) // (dlen + 1) or len(data) != k * dlen:
        return E_ARG
    n = p._begin(buf, BROADCAST, SYNC_WRITE, 2 + k * (dlen + 1))
    if n < 0:
        return n
    buf[5] = addr
    buf[6] = dlen
    w = 7
    for j in range(k):
        if ids[j] < 0 or ids[j] > MAX_ID:
            return E_ARG
        buf[w] = ids[j]
        w += 1
        for i in range(dlen):
            buf[w] = data[j * dlen + i]
            w += 1
    return p._finish(buf, n)


# --- driver operations (called as Driver methods) -------------------------------
async def _write_u8(drv, sid, addr, value, accept=None):
    await drv._request(sid, build_write_u8(drv._tx, sid, addr, value), 0, accept)
    return drv._st[2]


async def _eeprom_u8(drv, sid, addr, value, new_id=None):
    # Unlock, write, lock again (at the new id after an id change).
    await _write_u8(drv, sid, LOCK, 0)
    accept = None if new_id is None else (sid, new_id)
    await _write_u8(drv, sid, addr, value, accept)
    at = sid if new_id is None else new_id
    await _write_u8(drv, at, LOCK, 1)


class Ops:
    # Methods of Driver, copied onto it by Driver.__getattr__ on first use.
    async def read(self, sid, addr, count):
        if count < 1 or count > len(self._rx) - _STATUS:
            raise CommandError("ST3215 read of 1-%d bytes only" % (len(self._rx) - _STATUS))
        async with self.lock:
            o = await self._request(sid, p.build_read(self._tx, sid, addr, count), count)
            return self._st[2], bytes(self._rx[o:o + count])

    def torque(self, sid, on):
        return self._ack(build_write_u8, sid, TORQUE, 1 if on else 0)

    async def torque_many(self, ids, on):
        async with self.lock:
            v = 1 if on else 0
            await asyncio.sleep(0)
            self._io(build_sync_write(self._tx, TORQUE, 1, ids, bytes([v] * len(ids))))

    def calibrate(self, sid):
        # Torque register = 128: the present position becomes the middle (2048).
        return self._ack(build_write_u8, sid, TORQUE, CALIBRATE)

    async def set_mode(self, sid, mode):
        async with self.lock:
            self.modes.pop(sid, None)
            await _eeprom_u8(self, sid, MODE, mode)
            self.modes[sid] = mode

    async def set_id(self, old, new):
        async with self.lock:
            if await self._request(new, p.build_ping(self._tx, new), quiet=True) > 0:
                raise CommandError("ST3215 id %d is already in use" % new, 409)
            await self._request(old, p.build_ping(self._tx, old))
            await _eeprom_u8(self, old, ID, new, new)
            if old in self.modes:
                self.modes[new] = self.modes.pop(old)
            try:
                await self._request(new, p.build_ping(self._tx, new))
            except CommandError:
                raise CommandError("ST3215 id %d: no reply at the new id %d" % (old, new), _NO_REPLY)
