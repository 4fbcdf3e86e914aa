# ST3215 / STS3215 packet codec, the Python twin of the C core (stbus_core.c):
# same packets, same parser rules and the same E_* codes. Packets are built into
# a caller's buffer and parsed in place, so the device path allocates nothing
# per packet beyond the reply. This module holds what the running app uses
# (ping, read, WritePosEx, SYNC_WRITE moves, SYNC_READ); the other builders and
# the control table's names are in admin.py, served from here on first use.
from ..compat import const

BROADCAST = const(0xFE)
MAX_ID = const(0xFD)         # highest id a servo answers from
_MAX_PARAMS = const(253)      # LEN byte = params + 2
MAX_PACKET = const(259)      # FF FF ID LEN + LEN bytes

PING = const(0x01)
READ = const(0x02)
WRITE = const(0x03)
SYNC_READ = const(0x82)
SYNC_WRITE = const(0x83)

ACC = const(41)              # WritePosEx starts here: acc, pos, time, speed
MOVE_LEN = const(7)

# Parser failures, ordered like the C core: more negative = more specific.
E_ARG = const(-1)
E_SPACE = const(-2)
E_NONE = const(-3)           # no header at all (e.g. a timeout)
E_LENGTH = const(-4)         # header found, LEN impossible or not the expected one
E_INCOMPLETE = const(-5)     # a plausible packet runs past the end
E_ID = const(-6)             # a valid packet from another id
E_CHECKSUM = const(-7)

# E_NONE down to E_CHECKSUM; E_NONE: bytes came, but no FF FF header among them
_REASONS = ("no status packet", "bad length", "truncated", "wrong id", "bad checksum")


def __getattr__(name):
    # loaded on first use: the rare builders and register names (admin.py, ~3 KiB of heap)
    from . import admin

    return getattr(admin, name)


def reason(code):
    return _REASONS[E_NONE - code] if E_CHECKSUM <= code <= E_NONE else "error %d" % code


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
# _begin writes the header; the builder fills the params only if it succeeded
# and _finish adds the checksum (it passes an E_* code through).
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
    if n > 0:
        buf[n - 1] = checksum(buf, 2, n - 1)
    return n


def build_ping(buf, sid):
    return _finish(buf, _begin(buf, sid, PING, 0))


def build_read(buf, sid, addr, count):
    n = _begin(buf, sid, READ, 2)
    if n > 0:
        buf[5] = addr
        buf[6] = count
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
    if n > 0:
        buf[5] = ACC
        move_payload(buf, 6, pos, speed, acc)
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
