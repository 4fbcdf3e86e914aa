# Async ST3215 driver on a bus (stbus.Bus or its Python twin). One lock keeps
# HTTP, BLE, console and telemetry from interleaving transactions; every request
# has the bus's bounded timeout, its reply is checked (id, length, checksum) and
# a transient failure is retried once. Values are validated by the command layer.
import asyncio

from ..compat import const, ticks_diff, ticks_ms
from ..errors import CommandError
from . import protocol as p

_STATE_ADDR = const(56)   # present position .. present current (56..70)
_STATE_LEN = const(15)
_CHUNK = const(16)        # ids per SYNC_READ: 16 replies fit the UART's 512-byte buffer
_STATUS = const(6)        # a status packet without params
_NO_REPLY = const(504)
_BAD_REPLY = const(502)


def decode_state(buf, o):
    # The 15 bytes from address 56, decoded (register units, sign applied).
    return {
        "position": p.sm_decode(p.get_u16(buf, o), 15),
        "speed": p.sm_decode(p.get_u16(buf, o + 2), 15),
        "load": p.sm_decode(p.get_u16(buf, o + 4), 10),
        "voltage": buf[o + 6],
        "temperature": buf[o + 7],
        "moving": buf[o + 10],
        "current": p.sm_decode(p.get_u16(buf, o + 13), 15),
    }


def _built(n):
    # A builder's E_* code must never become a slice of the last packet.
    if n <= 0:
        raise CommandError("ST3215 packet not built (%s)" % ("too big" if n == p.E_SPACE else "bad arguments"))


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

    # --- one transaction (called with the lock held) -----------------------
    def _once(self, sid, ntx, nparams, accept, count_timeout):
        _built(ntx)
        self.stats["transactions"] += 1
        try:
            n = self.bus.transact(self._txmv[:ntx], self._rx, _STATUS + nparams)
        except OSError as e:
            raise CommandError("ST3215 bus error (%s)" % e, _BAD_REPLY)
        r = p.parse_status(self._rx, n, sid if accept is None else -1, nparams, self._st)
        if r >= 0 and accept is not None and self._st.id not in accept:
            r = p.E_ID
        if r >= 0:
            return r, n
        if n == 0:
            if count_timeout:
                self.stats["timeouts"] += 1
        else:
            self.stats["bad_replies"] += 1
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
                self._drain()  # let a late or broken reply die out before retrying
            await asyncio.sleep(0)
            r, n = self._once(sid, ntx, nparams, accept, not quiet)
        if r >= 0:
            return self._st.params
        if quiet:
            return -1
        if n == 0:
            raise CommandError("ST3215 id %d: no reply" % sid, _NO_REPLY)
        raise CommandError("ST3215 id %d: bad reply (%s)" % (sid, p.reason(r)), _BAD_REPLY)

    def _drain(self):
        try:
            self.bus.transact(b"", self._rx, len(self._rx))
        except OSError:
            pass

    def _send(self, ntx):
        # Broadcast (SYNC_WRITE): no reply comes; the bus drops the echo.
        _built(ntx)
        self.stats["transactions"] += 1
        try:
            self.bus.write(self._txmv[:ntx])
        except OSError as e:
            raise CommandError("ST3215 bus error (%s)" % e, _BAD_REPLY)

    async def _write_u8(self, sid, addr, value, accept=None):
        n = p.build_write_u8(self._tx, sid, addr, value)
        await self._request(sid, n, 0, accept)
        return self._st.error

    # --- operations ----------------------------------------------------------
    async def ping(self, sid):
        # The servo's status error byte (0 = healthy); raises if it does not answer.
        async with self.lock:
            await self._request(sid, p.build_ping(self._tx, sid))
            return self._st.error

    async def probe(self, sid):
        # True if sid answers a ping; then its mode is read too (for mode checks).
        async with self.lock:
            if await self._request(sid, p.build_ping(self._tx, sid), quiet=True) < 0:
                self.modes.pop(sid, None)
                return False
            o = await self._request(sid, p.build_read(self._tx, sid, p.MODE, 1), 1, quiet=True)
            if o > 0:
                self.modes[sid] = self._rx[o]
            return True

    async def mode(self, sid):
        # The MODE register, from the cache or read now.
        if sid not in self.modes:
            err, raw = await self.read(sid, p.MODE, 1)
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

    async def read(self, sid, addr, count):
        if count < 1 or count > len(self._rx) - _STATUS:
            raise CommandError("ST3215 read of 1-%d bytes only" % (len(self._rx) - _STATUS))
        async with self.lock:
            o = await self._request(sid, p.build_read(self._tx, sid, addr, count), count)
            return self._st.error, bytes(self._rx[o:o + count])

    async def state(self, sid):
        async with self.lock:
            o = await self._request(sid, p.build_read(self._tx, sid, _STATE_ADDR, _STATE_LEN), _STATE_LEN)
            d = decode_state(self._rx, o)
            d["error"] = self._st.error
            d["position_raw"] = p.get_u16(self._rx, o)
            d["load_raw"] = p.get_u16(self._rx, o + 4)
            return d

    async def move(self, sid, pos, speed, acc):
        async with self.lock:
            await self._request(sid, p.build_move(self._tx, sid, pos, speed, acc))
            return self._st.error

    async def move_many(self, moves):
        # moves: [(id, pos, speed, acc), ...] in one SYNC_WRITE: they start together.
        async with self.lock:
            await asyncio.sleep(0)
            self._send(p.build_sync_move(self._tx, moves))

    async def torque(self, sid, on):
        async with self.lock:
            return await self._write_u8(sid, p.TORQUE, 1 if on else 0)

    async def torque_many(self, ids, on):
        async with self.lock:
            v = 1 if on else 0
            await asyncio.sleep(0)
            self._send(p.build_sync_write(self._tx, p.TORQUE, 1, ids, bytes([v] * len(ids))))

    async def calibrate(self, sid):
        # Torque register = 128: the present position becomes the middle (2048).
        async with self.lock:
            return await self._write_u8(sid, p.TORQUE, p.CALIBRATE)

    async def _eeprom_u8(self, sid, addr, value, new_id=None):
        # Unlock, write, lock again (at the new id after an id change).
        await self._write_u8(sid, p.LOCK, 0)
        accept = None if new_id is None else (sid, new_id)
        await self._write_u8(sid, addr, value, accept)
        at = sid if new_id is None else new_id
        await self._write_u8(at, p.LOCK, 1)

    async def set_mode(self, sid, mode):
        async with self.lock:
            self.modes.pop(sid, None)
            await self._eeprom_u8(sid, p.MODE, mode)
            self.modes[sid] = mode

    async def set_id(self, old, new):
        async with self.lock:
            if await self._request(new, p.build_ping(self._tx, new), quiet=True) > 0:
                raise CommandError("ST3215 id %d is already in use" % new, 409)
            await self._request(old, p.build_ping(self._tx, old))
            await self._eeprom_u8(old, p.ID, new, new)
            if old in self.modes:
                self.modes[new] = self.modes.pop(old)
            try:
                await self._request(new, p.build_ping(self._tx, new))
            except CommandError:
                raise CommandError("ST3215 id %d: no reply at the new id %d" % (old, new), _NO_REPLY)

    async def sync_state(self, ids):
        # SYNC_READ of the state block for ids, in chunks; None for a silent id.
        out = {}
        st = self._st
        for k in range(0, len(ids), _CHUNK):
            chunk = ids[k:k + _CHUNK]
            async with self.lock:
                await asyncio.sleep(0)
                n = p.build_sync_read(self._tx, _STATE_ADDR, _STATE_LEN, chunk)
                _built(n)
                self.stats["transactions"] += 1
                try:
                    got = self.bus.transact(self._txmv[:n], self._rx, len(chunk) * (_STATUS + _STATE_LEN))
                except OSError as e:
                    raise CommandError("ST3215 bus error (%s)" % e, _BAD_REPLY)
                res = p.parse_sync_read(self._rx, got, chunk, _STATE_LEN, st)
                for j in range(len(chunk)):
                    r = res[j]
                    if r is None:
                        self.stats["timeouts"] += 1
                        out[chunk[j]] = None
                    else:
                        d = decode_state(self._rx, r[1])
                        d["error"] = r[0]
                        out[chunk[j]] = d
            await asyncio.sleep(0)
        return out
