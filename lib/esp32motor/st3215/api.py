# The codec's public API in one module: its names (instructions, E_* codes,
# sizes, the control table), Status, every builder and parser (protocol.py's,
# ops.py's and the ones the firmware never sends). Hosts and tests use it; the
# firmware itself never loads it.
from ..compat import const
from . import protocol as p
from .ops import build_move, build_sync_move, build_sync_write, build_write_u8, move_payload, sm_encode  # noqa: F401
from .protocol import (build_ping, build_read, build_sync_read, checksum, get_u16,  # noqa: F401
                       parse_status, parse_sync_offsets, parse_sync_read, sm_decode)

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


# --- codec ----------------------------------------------------------------------
def Status():
    # parse_status's output: [start, id, error, params offset, params count]
    return [0] * 5


def put_u16(buf, off, v):
    buf[off] = v & 0xFF
    buf[off + 1] = (v >> 8) & 0xFF


def build(buf, sid, inst, params=b""):
    n = p.begin(buf, sid, inst, len(params))
    if n > 0:
        for i in range(len(params)):
            buf[5 + i] = params[i]
    return p.finish(buf, n)


def build_action(buf, sid=BROADCAST):
    return build(buf, sid, ACTION)


def build_write(buf, sid, addr, data, inst=WRITE):
    if len(data) > _MAX_PARAMS - 1:
        return E_ARG
    n = p.begin(buf, sid, inst, len(data) + 1)
    if n > 0:
        buf[5] = addr
        for i in range(len(data)):
            buf[6 + i] = data[i]
    return p.finish(buf, n)


def build_reg_write(buf, sid, addr, data):
    return build_write(buf, sid, addr, data, REG_WRITE)
