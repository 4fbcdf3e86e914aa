# ST3215 / STS3215 packet codec, the Python twin of the C core (stbus_core.c):
# same packets, same parser rules and the same E_* codes. Packets are built into
# a caller's buffer and parsed in place, so the device path allocates nothing
# per packet beyond the reply.
from ..compat import const

BROADCAST = const(0xFE)
MAX_ID = const(0xFD)         # highest id a servo answers from
_MAX_PARAMS = const(253)      # LEN byte = params + 2
MAX_PACKET = const(259)      # FF FF ID LEN + LEN bytes

PING = const(0x01)
READ = const(0x02)
WRITE = const(0x03)
REG_WRITE = const(0x04)
ACTION = const(0x05)
SYNC_READ = const(0x82)
SYNC_WRITE = const(0x83)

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
ACC = const(41)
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

MOVE_LEN = const(7)          # WritePosEx at ACC: acc, pos, time, speed
MODE_SERVO = const(0)
MODE_WHEEL = const(1)
CALIBRATE = const(128)       # written to TORQUE

# Parser failures, ordered like the C core: more negative = more specific.
E_ARG = const(-1)
E_SPACE = const(-2)
E_NONE = const(-3)           # no header at all (e.g. a timeout)
E_LENGTH = const(-4)         # header found, LEN impossible or not the expected one
E_INCOMPLETE = const(-5)     # a plausible packet runs past the end
E_ID = const(-6)             # a valid packet from another id
E_CHECKSUM = const(-7)

_REASONS = {
    E_NONE: "no status packet",  # bytes came, but no FF FF header among them
    E_LENGTH: "bad length",
    E_INCOMPLETE: "truncated",
    E_ID: "wrong id",
    E_CHECKSUM: "bad checksum",
}


def reason(code):
    return _REASONS.get(code, "error %d" % code)


def checksum(buf, start, end):
    s = 0
    for i in range(start, end):
        s += buf[i]
    return ~s & 0xFF


def sm_encode(value, bit=15):
    # Sign-magnitude as the C++ SDK: |value| clamped below the sign bit.
    top = (1 << bit) - 1
    mag = -value if value < 0 else value
    if mag > top:
        mag = top
    if value < 0 and mag:
        mag |= 1 << bit
    return mag


def sm_decode(raw, bit=15):
    # Clears only the sign bit, as the vendor SDK does.
    m = 1 << bit
    if raw & m:
        return -(raw & ~m & 0xFFFF)
    return raw


def get_u16(buf, off):
    return buf[off] | (buf[off + 1] << 8)


def put_u16(buf, off, v):
    buf[off] = v & 0xFF
    buf[off + 1] = (v >> 8) & 0xFF


# --- building: each returns the packet length, or E_ARG / E_SPACE ----------
def _begin(buf, sid, inst, n_params):
    if sid < 0 or sid > BROADCAST or n_params < 0 or n_params > _MAX_PARAMS:
        return E_ARG
    if len(buf) < n_params + 6:
        return E_SPACE
    buf[0] = 0xFF
    buf[1] = 0xFF
    buf[2] = sid
    buf[3] = n_params + 2
    buf[4] = inst
    return n_params + 6


def _finish(buf, n):
    buf[n - 1] = checksum(buf, 2, n - 1)
    return n


def build(buf, sid, inst, params=b""):
    n = _begin(buf, sid, inst, len(params))
    if n < 0:
        return n
    for i in range(len(params)):
        buf[5 + i] = params[i]
    return _finish(buf, n)


def build_ping(buf, sid):
    return build(buf, sid, PING)


def build_action(buf, sid=BROADCAST):
    return build(buf, sid, ACTION)


def build_read(buf, sid, addr, count):
    n = _begin(buf, sid, READ, 2)
    if n < 0:
        return n
    buf[5] = addr
    buf[6] = count
    return _finish(buf, n)


def build_write(buf, sid, addr, data, inst=WRITE):
    if len(data) > _MAX_PARAMS - 1:
        return E_ARG
    n = _begin(buf, sid, inst, len(data) + 1)
    if n < 0:
        return n
    buf[5] = addr
    for i in range(len(data)):
        buf[6 + i] = data[i]
    return _finish(buf, n)


def build_reg_write(buf, sid, addr, data):
    return build_write(buf, sid, addr, data, REG_WRITE)


def build_write_u8(buf, sid, addr, value):
    # One-byte WRITE without a data object (torque, lock, id, mode).
    n = _begin(buf, sid, WRITE, 2)
    if n < 0:
        return n
    buf[5] = addr
    buf[6] = value & 0xFF
    return _finish(buf, n)


def move_payload(buf, off, pos, speed, acc):
    buf[off] = acc & 0xFF
    put_u16(buf, off + 1, sm_encode(pos, 15))
    buf[off + 3] = 0  # goal time: unused, speed rules
    buf[off + 4] = 0
    put_u16(buf, off + 5, sm_encode(speed, 15))


def build_move(buf, sid, pos, speed, acc, inst=WRITE):
    # The SDK's WritePosEx (inst=REG_WRITE: RegWritePosEx).
    n = _begin(buf, sid, inst, MOVE_LEN + 1)
    if n < 0:
        return n
    buf[5] = ACC
    move_payload(buf, 6, pos, speed, acc)
    return _finish(buf, n)


def build_sync_write(buf, addr, dlen, ids, data):
    # data: len(ids) rows of dlen bytes, row k for ids[k].
    k = len(ids)
    if k == 0 or dlen == 0 or k > (_MAX_PARAMS - 2) // (dlen + 1) or len(data) != k * dlen:
        return E_ARG
    n = _begin(buf, BROADCAST, SYNC_WRITE, 2 + k * (dlen + 1))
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
    return _finish(buf, n)


def build_sync_move(buf, moves):
    # One SYNC_WRITE of WritePosEx rows; moves: [(id, pos, speed, acc), ...].
    k = len(moves)
    if k == 0 or k > (_MAX_PARAMS - 2) // (MOVE_LEN + 1):
        return E_ARG
    n = _begin(buf, BROADCAST, SYNC_WRITE, 2 + k * (MOVE_LEN + 1))
    if n < 0:
        return n
    buf[5] = ACC
    buf[6] = MOVE_LEN
    w = 7
    for sid, pos, speed, acc in moves:
        if sid < 0 or sid > MAX_ID:
            return E_ARG
        buf[w] = sid
        move_payload(buf, w + 1, pos, speed, acc)
        w += MOVE_LEN + 1
    return _finish(buf, n)


def build_sync_read(buf, addr, dlen, ids):
    k = len(ids)
    if k == 0 or dlen == 0 or k > _MAX_PARAMS - 2:
        return E_ARG
    n = _begin(buf, BROADCAST, SYNC_READ, 2 + k)
    if n < 0:
        return n
    buf[5] = addr
    buf[6] = dlen
    for j in range(k):
        if ids[j] < 0 or ids[j] > MAX_ID:
            return E_ARG
        buf[7 + j] = ids[j]
    return _finish(buf, n)


# --- parsing ------------------------------------------------------------------
class Status:
    # Filled in place by parse_status: the params are buf[params:params + n].
    def __init__(self):
        self.start = 0
        self.id = 0
        self.error = 0
        self.params = 0
        self.n = 0


def parse_status(buf, n, expect_id=-1, expect_params=-1, st=None, start=0):
    # First valid status packet in buf[start:n], resynchronising on FF FF after
    # garbage. Returns the offset one past it, or the most specific E_* seen.
    why = E_NONE
    i = start
    while i + 1 < n:
        if buf[i] != 0xFF or buf[i + 1] != 0xFF:
            i += 1
            continue
        if i + 4 > n:
            if E_INCOMPLETE < why:
                why = E_INCOMPLETE
            break
        sid = buf[i + 2]
        ln = buf[i + 3]
        if sid > MAX_ID or ln < 2 or (expect_params >= 0 and ln != expect_params + 2):
            if E_LENGTH < why:
                why = E_LENGTH
            i += 1
            continue
        end = i + 4 + ln
        if end > n:
            if E_INCOMPLETE < why:
                why = E_INCOMPLETE
            i += 1
            continue
        if checksum(buf, i + 2, end - 1) != buf[end - 1]:
            if E_CHECKSUM < why:
                why = E_CHECKSUM
            i += 1
            continue
        if expect_id >= 0 and sid != expect_id:
            if E_ID < why:
                why = E_ID
            i = end  # a genuine packet for someone else: skip it whole
            continue
        if st is not None:
            st.start = i
            st.id = sid
            st.error = buf[i + 4]
            st.params = i + 5
            st.n = ln - 2
        return end
    return why


def parse_sync_read(buf, n, ids, dlen, st=None):
    # Back-to-back replies to SYNC_READ(ids, dlen) in list order. Returns a list
    # aligned with ids: (error, params offset) per answer, None where missing.
    if st is None:
        st = Status()
    out = [None] * len(ids)
    pos = 0
    nxt = 0
    while nxt < len(ids) and pos < n:
        r = parse_status(buf, n, -1, dlen, st, pos)
        if r <= 0:
            break
        pos = r
        j = nxt
        while j < len(ids) and ids[j] != st.id:
            j += 1
        if j == len(ids):
            continue  # stray or duplicate reply
        out[j] = (st.error, st.params)
        nxt = j + 1
    return out
