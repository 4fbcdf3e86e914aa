# Async ST3215 driver on a bus (stbus.Bus or its Python twin). One lock keeps
# HTTP, BLE, console and telemetry from interleaving transactions; every request
# has the bus's bounded timeout, its reply is checked (id, length, checksum) and
# a transient failure is retried once. Values are validated by the command layer.
# Here: what the running app uses (scan, ping, state, moves, telemetry); the
# setup operations (torque, calibrate, set_mode, set_id, read) are in admin.py.
import asyncio

from ..compat import const, ticks_diff, ticks_ms
from ..errors import CommandError
from . import protocol as p

_MODE = const(33)         # the MODE register
_STATE_ADDR = const(56)   # present position .. present current (56..70)
_STATE_LEN = const(15)
_CHUNK = const(16)        # ids per SYNC_READ: 16 replies fit the UART's 512-byte buffer
_STATUS = const(6)        # a status packet without params
_NO_REPLY = const(504)
_BAD_REPLY = const(502)


def decode_state(buf, o):
    # The 15 bytes from address 56, decoded (register units, sign applied).
    d = p.sm_decode
    w = p.get_u16
    return {
        "position": d(w(buf, o), 15),
        "speed": d(w(buf, o + 2), 15),
        "load": d(w(buf, o + 4), 10),
        "voltage": buf[o + 6],
        "temperature": buf[o + 7],
        "moving": buf[o + 10],
        "current": d(w(buf, o + 13), 15),
    }


class Driver:
    def __init__(self, bus, log=print):
        self.bus = bus
        self.log = log
        self.lock = asyncio.Lock()
        self._tx = bytearray(p.MAX_PACKET)
        self._txmv = memoryview(self._tx)
        self._rx = bytearray(_CHUNK * (_STATUS + _STATE_LEN))
        self._st = p.Status()
        # error counters for /state; scan_ms: how long the last scan took
        self.stats = {"transactions": 0, "timeouts": 0, "bad_replies": 0, "retries": 0}
        self.scan_ms = None
        self.modes = {}  # id -> MODE register, learnt by scans and set_mode

    def __getattr__(self, name):
        # loaded on first use: the setup operations (admin.Ops), ~3 KiB of heap;
        # each becomes a method of Driver, so this runs once per name.
        from . import admin

        setattr(Driver, name, getattr(admin.Ops, name))
        return getattr(self, name)

    # --- one transaction (called with the lock held) -----------------------
    def _io(self, ntx, n=-1):
        # ntx bytes of _tx out, then up to n reply bytes into _rx (n -1: a
        # broadcast, no reply; the bus drops the echo). Returns the count read.
        if ntx <= 0:  # a builder's E_* code must never become a slice of the last packet
            raise CommandError("ST3215 packet not built (%s)" % ("too big" if ntx == p.E_SPACE else "bad arguments"))
        self.stats["transactions"] += 1
        try:
            if n < 0:
                return self.bus.write(self._txmv[:ntx])
            return self.bus.transact(self._txmv[:ntx], self._rx, n)
        except OSError as e:
            raise CommandError("ST3215 bus error (%s)" % e, _BAD_REPLY)

    def _once(self, sid, ntx, nparams, accept, count_timeout):
        n = self._io(ntx, _STATUS + nparams)
        r = p.parse_status(self._rx, n, sid if accept is None else -1, nparams, self._st)
        if r >= 0 and accept is not None and self._st.id not in accept:
            r = p.E_ID
        if r < 0:
            if n:
                self.stats["bad_replies"] += 1
            elif count_timeout:
                self.stats["timeouts"] += 1
        return r, n

    async def _request(self, sid, ntx, nparams=0, accept=None, quiet=False):
        # Request + status reply, one retry. Returns the params offset in _rx.
        # quiet: silence is an answer (scans), not an error to count or raise.
        # The loop runs before every transaction, so none follows another unbroken.
        await asyncio.sleep(0)
        r, n = self._once(sid, ntx, nparams, accept, not quiet)
        if r < 0:
            self.stats["retries"] += 1
            if n and not quiet:
                await asyncio.sleep(0)
                try:  # let a late or broken reply die out before retrying
                    self.bus.transact(b"", self._rx, len(self._rx))
                except OSError:
                    pass
            await asyncio.sleep(0)
            r, n = self._once(sid, ntx, nparams, accept, not quiet)
        if r >= 0:
            return self._st.params
        if quiet:
            return -1
        if n == 0:
            raise CommandError("ST3215 id %d: no reply" % sid, _NO_REPLY)
        raise CommandError("ST3215 id %d: bad reply (%s)" % (sid, p.reason(r)), _BAD_REPLY)

    # --- operations ----------------------------------------------------------
    async def _ack(self, build, sid, *args):
        # One request built by build(_tx, sid, *args); the reply's status error
        # byte (0 = healthy). Raises if the servo does not answer.
        async with self.lock:
            await self._request(sid, build(self._tx, sid, *args))
            return self._st.error

    def ping(self, sid):
        return self._ack(p.build_ping, sid)

    async def probe(self, sid):
        # True if sid answers a ping; then its mode is read too (for mode checks).
        async with self.lock:
            if await self._request(sid, p.build_ping(self._tx, sid), quiet=True) < 0:
                self.modes.pop(sid, None)
                return False
            o = await self._request(sid, p.build_read(self._tx, sid, _MODE, 1), 1, quiet=True)
            if o > 0:
                self.modes[sid] = self._rx[o]
            return True

    async def mode(self, sid):
        # The MODE register, from the cache (scans fill it) or read now.
        if sid not in self.modes:
            err, raw = await self.read(sid, _MODE, 1)
            self.modes[sid] = raw[0]
        return self.modes[sid]

    async def scan(self, frm=1, to=20):
        # Ping each id in turn, yielding between ids so nothing else starves.
        t0 = ticks_ms()
        found = []
        for sid in range(frm, to + 1):
            if await self.probe(sid):
                found.append(sid)
            await asyncio.sleep(0)
        self.scan_ms = ticks_diff(ticks_ms(), t0)
        return found

    async def state(self, sid):
        async with self.lock:
            o = await self._request(sid, p.build_read(self._tx, sid, _STATE_ADDR, _STATE_LEN), _STATE_LEN)
            d = decode_state(self._rx, o)
            d["error"] = self._st.error
            d["position_raw"] = p.get_u16(self._rx, o)
            d["load_raw"] = p.get_u16(self._rx, o + 4)
            return d

    def move(self, sid, pos, speed, acc):
        return self._ack(p.build_move, sid, pos, speed, acc)

    async def move_many(self, moves):
        # moves: [(id, pos, speed, acc), ...] in one SYNC_WRITE: they start together.
        async with self.lock:
            await asyncio.sleep(0)
            self._io(p.build_sync_move(self._tx, moves))

    async def sync_state(self, ids):
        # SYNC_READ of the state block for ids, in chunks; None for a silent id.
        out = {}
        for k in range(0, len(ids), _CHUNK):
            chunk = ids[k:k + _CHUNK]
            async with self.lock:
                await asyncio.sleep(0)
                got = self._io(p.build_sync_read(self._tx, _STATE_ADDR, _STATE_LEN, chunk),
                               len(chunk) * (_STATUS + _STATE_LEN))
                for sid, r in zip(chunk, p.parse_sync_read(self._rx, got, chunk, _STATE_LEN, self._st)):
                    if r is None:
                        self.stats["timeouts"] += 1
                        d = None
                    else:
                        d = decode_state(self._rx, r[1])
                        d["error"] = r[0]
                    out[sid] = d
            await asyncio.sleep(0)
        return out
