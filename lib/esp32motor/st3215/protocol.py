# ST3215 / STS3215 packet codec, the Python twin of the C core (stbus_core.c):
# same packets, same parser rules and the same E_* codes. Packets are built into
# a caller's buffer and parsed in place, so the device path allocates nothing
# per packet beyond the reply. This module holds what the boot scan and the
# telemetry use (ping, read, SYNC_READ) with private constants; the st verbs'
# builders are in ops.py (reached through the forwarding stubs below), and the
# public API for hosts and tests (MAX_PACKET, E_*, Status, every builder, the
# control table's names) is api.py, which the firmware never loads.
from ..compat import const

_BROADCAST = const(0xFE)
_MAX_ID = const(0xFD)         # highest id a servo answers from
_MAX_PARAMS = const(253)      # LEN byte = params + 2

_PING = const(0x01)
_READ = const(0x02)
_WRITE = const(0x03)
_SYNC_READ = const(0x82)

# Parser failures, ordered like the C core: more negative = more specific.
_E_ARG = const(-1)
_E_SPACE = const(-2)
_E_NONE = const(-3)           # no header at all (e.g. a timeout)
_E_LENGTH = const(-4)         # header found, LEN impossible or not the expected one
_E_INCOMPLETE = const(-5)     # a plausible packet runs past the end
_E_ID = const(-6)             # a valid packet from another id
_E_CHECKSUM = const(-7)


# This module is the Python codec object the driver builds and parses with
# (the C module's stbus.codec has the same functions): the hot ones here, the
# st verbs' builders in ops.py, loaded by the first of them (which the first
# st verb loads anyway) through these stubs.
def build_move(buf, sid, pos, speed, acc, inst=_WRITE):
    from .ops import build_move
    return build_move(buf, sid, pos, speed, acc, inst)


def build_sync_move(buf, moves):
    from .ops import build_sync_move
    return build_sync_move(buf, moves)


def build_write_u8(buf, sid, addr, value):
    from .ops import build_write_u8
    return build_write_u8(buf, sid, addr, value)


def build_sync_write(buf, addr, dlen, ids, data):
    from .ops import build_sync_write
    return build_sync_write(buf, addr, dlen, ids, data)


def checksum(buf, start, end):
    s = 0
    for i in range(start, end):
        s += buf[i]
    return ~s & 0xFF


def sm_decode(raw, bit=15):
    # Clears only the sign bit, as the vendor SDK does.
    m = 1 << bit
    return -(raw & ~m & 0xFFFF) if raw & m else raw


def get_u16(buf, off):
    return buf[off] | buf[off + 1] << 8


# --- building: each returns the packet length, or E_ARG / E_SPACE ----------
# begin writes the header; the builder fills the params only if it succeeded
# and finish adds the checksum (it passes an E_* code through).
def begin(buf, sid, inst, n_params):
    if sid < 0 or sid > _BROADCAST or n_params < 0 or n_params > _MAX_PARAMS:
        return _E_ARG
    if len(buf) < n_params + 6:
        return _E_SPACE
    buf[0] = 0xFF
    buf[1] = 0xFF
    buf[2] = sid
    buf[3] = n_params + 2
    buf[4] = inst
    return n_params + 6


def finish(buf, n):
    if n > 0:
        buf[n - 1] = checksum(buf, 2, n - 1)
    return n


def build_ping(buf, sid):
    return finish(buf, begin(buf, sid, _PING, 0))


def build_read(buf, sid, addr, count):
    n = begin(buf, sid, _READ, 2)
    if n > 0:
        buf[5] = addr
        buf[6] = count
    return finish(buf, n)


def build_sync_read(buf, addr, dlen, ids):
    k = len(ids)
    if k == 0 or dlen == 0 or k > _MAX_PARAMS - 2:
        return _E_ARG
    n = begin(buf, _BROADCAST, _SYNC_READ, 2 + k)
    if n < 0:
        return n
    buf[5] = addr
    buf[6] = dlen
    for j in range(k):
        if ids[j] < 0 or ids[j] > _MAX_ID:
            return _E_ARG
        buf[7 + j] = ids[j]
    return finish(buf, n)


# --- parsing ------------------------------------------------------------------
# st (api.Status()): a list parse_status fills in place,
# [start, id, error, params offset, params count]; the params are
# buf[st[3]:st[3] + st[4]].
def parse_status(buf, n, expect_id=-1, expect_params=-1, st=None, start=0):
    # First valid status packet in buf[start:n], resynchronising on FF FF after
    # garbage. Returns the offset one past it, or the most specific E_* seen.
    why = _E_NONE
    while start + 1 < n:
        i = start
        start += 1
        if buf[i] != 0xFF or buf[i + 1] != 0xFF:
            continue
        e = _E_INCOMPLETE  # a header cut short, or a packet running past n
        if i + 4 <= n:
            sid = buf[i + 2]
            ln = buf[i + 3]
            end = i + 4 + ln
            if sid > _MAX_ID or ln < 2 or (expect_params >= 0 and ln != expect_params + 2):
                e = _E_LENGTH
            elif end > n:
                pass
            elif checksum(buf, i + 2, end - 1) != buf[end - 1]:
                e = _E_CHECKSUM
            elif expect_id >= 0 and sid != expect_id:
                e = _E_ID
                start = end  # a genuine packet for someone else: skip it whole
            else:
                if st is not None:
                    st[0] = i
                    st[1] = sid
                    st[2] = buf[i + 4]
                    st[3] = i + 5
                    st[4] = ln - 2
                return end
        if e < why:
            why = e
    return why


def parse_sync_offsets(buf, n, ids, dlen, offs):
    # The driver's hot path: the replies to SYNC_READ(ids, dlen) located in
    # place, nothing allocated. offs[k] = params offset of ids[k]'s reply in
    # buf (its error byte is at offs[k] - 1), or -1 when it did not answer.
    # Returns how many answered.
    st = _ST
    k = len(ids)
    for j in range(k):
        offs[j] = -1
    pos = nxt = count = 0
    while nxt < k and pos < n:
        pos = parse_status(buf, n, -1, dlen, st, pos)
        if pos <= 0:
            break
        j = nxt
        while j < k and ids[j] != st[1]:
            j += 1
        if j < k:  # else a stray or duplicate reply
            offs[j] = st[3]
            count += 1
            nxt = j + 1
    return count


_ST = [0] * 5  # parse_sync_offsets' scratch status


def parse_sync_read(buf, n, ids, dlen, st=None):
    # The same as a list aligned with ids: (error, params offset) per answer,
    # None where missing (st: kept for callers, unused).
    k = len(ids)
    offs = [-1] * k
    parse_sync_offsets(buf, n, ids, dlen, offs)
    return [None if o < 0 else (buf[o - 1], o) for o in offs]
