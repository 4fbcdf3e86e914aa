# Async ST3215 driver on a bus (stbus.Bus or its Python twin). One lock keeps
# HTTP, BLE, console and telemetry from interleaving transactions; every request
# has the bus's bounded timeout, its reply is checked (id, length, checksum) and
# a transient failure is retried once. Values are validated by the command layer.
# Packets are built and parsed through one codec object: stbus.codec when the
# firmware has the C module, else the Python codec (protocol.py), same functions
# and results. The buffers are the driver's own, allocated once: a transaction
# allocates no packet, slice or list, only the result it returns (and the
# coroutine frames of the calls, which every async call costs).
# Parts, each loaded by the first call of one of its operations (the forwarding
# stubs at the end of Driver):
#   driver  what the running app uses: one transaction, the boot scan, the
#           telemetry (always loaded)
#   ops     the st verbs' everyday operations: ping, state, moves, torque, mode
#   admin   the setup operations: raw reads, calibration, mode and id changes
#           (cold: released after each call, esp32motor.cold)
import asyncio

from .. import cold
from ..compat import const, ticks_diff, ticks_ms
from ..errors import CommandError
from . import protocol as p

_ADMIN = "esp32motor.st3215.admin"
_MODE = const(33)         # the MODE register
_STATE_ADDR = const(56)   # present position .. present current (56..70)
_STATE_LEN = const(15)
_CHUNK = const(16)        # ids per SYNC_READ: 16 replies fit the UART's 512-byte buffer
_STATUS = const(6)        # a status packet without params
_MAX_PACKET = const(259)  # FF FF ID LEN + LEN bytes
_E_SPACE = const(-2)      # protocol's E_* codes
_E_NONE = const(-3)
_E_ID = const(-6)
_NO_REPLY = const(504)
_BAD_REPLY = const(502)
_SLICE_US = const(2000)   # longest the bus holds the event loop at once


def decode_state(buf, o, error):
    # The 15 bytes from address 56, decoded (register units, sign applied as
    # protocol.sm_decode does: only the sign bit cleared), inline: this runs
    # for every servo of every telemetry cycle.
    pos = buf[o] | buf[o + 1] << 8
    spd = buf[o + 2] | buf[o + 3] << 8
    load = buf[o + 4] | buf[o + 5] << 8
    cur = buf[o + 13] | buf[o + 14] << 8
    s = {
        "position": -(pos & 0x7FFF) if pos & 0x8000 else pos,
        "speed": -(spd & 0x7FFF) if spd & 0x8000 else spd,
        "load": -(load & 0xFBFF) if load & 0x400 else load,
        "voltage": buf[o + 6],
        "temperature": buf[o + 7],
        "moving": buf[o + 10],
        "current": -(cur & 0x7FFF) if cur & 0x8000 else cur,
    }
    s["error"] = error  # (GET /st/<id> writes these in http/st.py's order)
    return s


class Driver:
    def __init__(self, bus, log=print, codec=None):
        self.bus = bus
        self.log = log  # the one warning below
        self.echoed = False  # a reply was our own request: said once
        self.codec = p if codec is None else codec
        self.lock = asyncio.Lock()
        self.tx = memoryview(bytearray(_MAX_PACKET))  # builders fill it, the bus sends slices
        self._txv = {}  # packet length -> the slice of tx sent, made once per length
        self.rx = bytearray(_CHUNK * (_STATUS + _STATE_LEN))
        self.status = [0] * 5  # parse_status's [start, id, error, params offset, count]
        self._offs = [-1] * _CHUNK  # parse_sync_offsets' output
        self._ids = None  # the last id list sync_state read, and its chunks as bytes
        self._chunks = ()
        # error counters for /state; scan_ms: how long the last scan took
        self.stats = {"transactions": 0, "timeouts": 0, "bad_replies": 0, "retries": 0}
        self.scan_ms = None
        self.modes = {}  # id -> MODE register, learnt by scans and set_mode

    # --- one transaction (called with the lock held, but ack) ---------------
    async def ack(self, build, sid, *args):
        # One request built by build(tx, sid, *args) (a function of the
        # codec), under the lock; the reply's status error byte (0 = healthy).
        # Raises if the servo does not answer.
        async with self.lock:
            await self.request(sid, build(self.tx, sid, *args))
            return self.status[2]

    async def exchange(self, ntx, n=-1):
        # ntx bytes of tx out, then up to n reply bytes into rx (n -1: a
        # broadcast, no reply; the bus drops the echo). Returns the count read.
        if ntx <= 0:  # a builder's E_* code must never become a slice of the last packet
            raise CommandError("ST3215 packet not built (%s)" % ("too big" if ntx == _E_SPACE else "bad arguments"))
        self.stats["transactions"] += 1
        tx = self._txv.get(ntx)
        if tx is None:
            tx = self._txv[ntx] = self.tx[:ntx]
        return await self._xfer(tx, n if n > 0 else 0)

    async def _xfer(self, tx, n):
        # One transaction in slices of at most _SLICE_US (bus.poll), the
        # event loop running between them: a silent servo's timeout never
        # holds the loop (README "Nothing blocks the loop").
        bus = self.bus
        try:
            bus.start(tx, self.rx, n)
            try:
                while True:
                    r = bus.poll(_SLICE_US)
                    if r >= 0:
                        return r
                    await asyncio.sleep(0)
            except asyncio.CancelledError:
                while bus.poll(_SLICE_US) < 0:  # finished here, so the bus is free for the next
                    pass
                raise
        except OSError as e:
            raise CommandError("ST3215 bus error (%s)" % e, _BAD_REPLY)

    async def request(self, sid, ntx, nparams=0, accept=None, quiet=False):
        # Request + status reply, one retry. Returns the params offset in rx.
        # quiet: silence is an answer (scans), not an error to count or raise.
        # The loop runs before every transaction, so none follows another unbroken.
        stats = self.stats
        st = self.status
        for retry in (0, 1):
            if retry:
                if not quiet:  # a scan's silent ids are answers, not faults (counted below if saved)
                    stats["retries"] += 1
                if n and not quiet:
                    await asyncio.sleep(0)
                    try:  # let a late or broken reply die out before retrying
                        await self._xfer(b"", len(self.rx))
                    except CommandError:
                        pass
            await asyncio.sleep(0)
            n = await self.exchange(ntx, _STATUS + nparams)
            r = self.codec.parse_status(self.rx, n, sid if accept is None else -1, nparams, st)
            if r >= 0 and accept is not None and st[1] not in accept:
                r = _E_ID
            if r >= 0:
                if retry and quiet:
                    stats["retries"] += 1  # the retry found a servo a lost reply would have hidden
                if st[2] and not self.echoed:  # a status error: rare, unless it is an echo
                    self._echo_check(ntx, n)
                return st[3]
            if n:
                stats["bad_replies"] += 1
            elif not quiet:
                stats["timeouts"] += 1
        if quiet:
            return -1
        if n == 0:
            raise CommandError("ST3215 id %d: no reply" % sid, _NO_REPLY)
        # r is E_NONE (bytes came, but no FF FF header among them) .. E_CHECKSUM
        why = "no status packet/bad length/truncated/wrong id/bad checksum".split("/")[_E_NONE - r]
        raise CommandError("ST3215 id %d: bad reply (%s)" % (sid, why), _BAD_REPLY)

    def _echo_check(self, ntx, n):
        # One-wire wiring without st_echo: the UART hears the request and it
        # parses as a reply (a ping's instruction byte as its "error"), so
        # every id seems to answer. Said once, with the fix.
        if n < ntx:
            return
        tx, rx = self.tx, self.rx
        for i in range(ntx):
            if tx[i] != rx[i]:
                return
        self.echoed = True
        self.log("st3215: the replies are our own requests echoed back (one-wire bus): set the board option "
                 "st_echo (tools/deploy.py --board with {\"st_echo\": true}; simulator: --st-echo)")

    # --- the boot scan and the telemetry ------------------------------------
    async def scan(self, frm, to):
        # Ping each id in turn (its mode is read too, for mode checks),
        # yielding between ids so nothing else starves.
        t0 = ticks_ms()
        found = []
        c = self.codec
        for sid in range(frm, to + 1):
            async with self.lock:
                if await self.request(sid, c.build_ping(self.tx, sid), quiet=True) < 0:
                    self.modes.pop(sid, None)
                else:
                    found.append(sid)
                    o = await self.request(sid, c.build_read(self.tx, sid, _MODE, 1), 1, quiet=True)
                    if o > 0:
                        self.modes[sid] = self.rx[o]
            await asyncio.sleep(0)
        self.scan_ms = ticks_diff(ticks_ms(), t0)
        return found

    async def sync_state(self, ids):
        # SYNC_READ of the state block for ids, one transaction per chunk (the
        # lock is released between them, so a command waits at most one);
        # {id: state, or None for a silent id}.
        if ids != self._ids:  # the chunks are made again only when the ids change
            self._ids = list(ids)
            self._chunks = [bytes(ids[k:k + _CHUNK]) for k in range(0, len(ids), _CHUNK)]
        out = {}
        c = self.codec
        rx = self.rx
        offs = self._offs
        for chunk in self._chunks:
            async with self.lock:
                await asyncio.sleep(0)
                got = await self.exchange(c.build_sync_read(self.tx, _STATE_ADDR, _STATE_LEN, chunk),
                               len(chunk) * (_STATUS + _STATE_LEN))
                c.parse_sync_offsets(rx, got, chunk, _STATE_LEN, offs)
                for j in range(len(chunk)):
                    o = offs[j]
                    if o < 0:
                        self.stats["timeouts"] += 1
                        out[chunk[j]] = None
                    else:
                        out[chunk[j]] = decode_state(rx, o, rx[o - 1])
            await asyncio.sleep(0)
        return out

    # --- on demand: the forwarding stubs of ops.py and admin.py -------------
    def ping(self, sid):
        from .ops import ping
        return ping(self, sid)

    def move(self, sid, pos, speed, acc):
        from .ops import move
        return move(self, sid, pos, speed, acc)

    def torque(self, sid, on):
        from .ops import torque
        return torque(self, sid, on)

    def move_many(self, moves):
        from .ops import move_many
        return move_many(self, moves)

    def torque_many(self, ids, on):
        from .ops import torque_many
        return torque_many(self, ids, on)

    def state(self, sid):
        from .ops import state
        return state(self, sid)

    def mode(self, sid):
        from .ops import mode
        return mode(self, sid)

    def read(self, sid, addr, count):
        return cold(_ADMIN, "read", self, sid, addr, count)

    def calibrate(self, sid):
        return cold(_ADMIN, "calibrate", self, sid)

    def set_mode(self, sid, mode):
        return cold(_ADMIN, "set_mode", self, sid, mode)

    def set_id(self, old, new):
        return cold(_ADMIN, "set_id", self, old, new)
