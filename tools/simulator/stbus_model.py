# Virtual ST3215 / STS3215 servos that answer the real protocol: a control table
# with EEPROM, SRAM and the lock, motion toward the goal at the commanded speed
# and acceleration, plausible load/voltage/temperature. Written in
# MicroPython-compatible Python: the simulator runs it in-process, the VM tests
# can too, and tools/stbus_sim.py puts it behind a pty.
try:
    from time import ticks_diff as _ticks_diff
    from time import ticks_ms as _ticks_ms
except ImportError:
    import time as _time

    def _ticks_ms():
        return int(_time.monotonic() * 1000)

    def _ticks_diff(a, b):
        return a - b


_MAX_ID = 0xFD
_BROADCAST = 0xFE
_TABLE = 71
_MAX_SPEED = 3400.0     # steps/s an STS3215 reaches at 12 V
_STEP_MS = 5            # integration step
_STALE_MS = 20          # a partial packet this old is dropped, as a servo's receiver times out


def _checksum(buf, start, end):
    s = 0
    for i in range(start, end):
        s += buf[i]
    return ~s & 0xFF


def packet(sid, byte4, params=b""):
    # FF FF id LEN inst/err params CHK
    out = bytearray(6 + len(params))
    out[0] = out[1] = 0xFF
    out[2] = sid
    out[3] = len(params) + 2
    out[4] = byte4
    out[5:5 + len(params)] = params
    out[-1] = _checksum(out, 2, len(out) - 1)
    return bytes(out)


def _sm(value, bit):
    top = (1 << bit) - 1
    mag = min(int(abs(value) + 0.5), top)
    return mag | (1 << bit) if value < 0 and mag else mag


def _unsm(raw, bit):
    m = 1 << bit
    return -(raw & (m - 1)) if raw & m else raw & (m - 1)


class Servo:
    def __init__(self, sid, position=2048):
        t = bytearray(_TABLE)
        t[3], t[4] = 777 & 0xFF, 777 >> 8   # model: STS3215
        t[5] = sid
        t[11], t[12] = 4095 & 0xFF, 4095 >> 8  # max angle limit
        t[48], t[49] = 1000 & 0xFF, 1000 >> 8  # torque limit
        t[55] = 1                              # EEPROM locked at power-up
        self.t = t
        self.pos = float(position)  # present position (offset applied)
        self.vel = 0.0              # steps/s, signed
        self.accel = 0.0
        self.temp = 26.0
        self.error = 0              # status error bits to report (tests set them)
        self.pending = None         # REG_WRITE (addr, data) waiting for ACTION
        self._set16(42, position)

    @property
    def id(self):
        return self.t[5]

    def _get16(self, a):
        return self.t[a] | (self.t[a + 1] << 8)

    def _set16(self, a, v):
        self.t[a] = v & 0xFF
        self.t[a + 1] = (v >> 8) & 0xFF

    def torque(self):
        return self.t[40] == 1

    def mode(self):
        return self.t[33]

    # --- motion ---------------------------------------------------------
    def advance(self, ms):
        left = ms
        while left > 0:
            dt = min(left, _STEP_MS)
            self._step(dt / 1000.0)
            left -= dt
        # warms toward 26 C + load, with a time constant of a minute
        target = 26.0 + abs(self.load()) / 25.0
        self.temp += (target - self.temp) * min(1.0, ms / 60000.0)

    def _limits(self):
        acc = self.t[41] * 100.0  # register unit: 100 steps/s^2; 0 = as fast as it can
        return acc if acc > 0 else 1e6

    def _step(self, dt):
        if not self.torque():
            self.vel = 0.0
            self.accel = 0.0
            self._set16(42, int(self.pos + 0.5))  # the goal follows a free shaft
            return
        a = self._limits()
        speed = _unsm(self._get16(46), 15)
        if self.mode() == 1:  # wheel: the goal speed is signed
            want = max(-_MAX_SPEED, min(_MAX_SPEED, float(speed)))
        else:
            vmax = float(abs(speed)) if speed else _MAX_SPEED
            vmax = min(vmax, _MAX_SPEED)
            lo, hi = self._get16(9), self._get16(11)
            goal = _unsm(self._get16(42), 15)
            if hi > lo:
                goal = max(lo, min(hi, goal))
            dist = goal - self.pos
            if abs(dist) < 0.5 and abs(self.vel) < a * dt:
                self.pos = float(goal)
                self.accel = -self.vel / dt if dt else 0.0
                self.vel = 0.0
                return
            brake = (2.0 * a * abs(dist)) ** 0.5
            want = min(vmax, brake) * (1 if dist > 0 else -1)
        dv = want - self.vel
        dv = max(-a * dt, min(a * dt, dv))
        self.accel = dv / dt if dt else 0.0
        old = self.pos
        self.vel += dv
        self.pos += self.vel * dt
        if self.mode() == 1:
            self.pos %= 4096.0
        elif (old - goal) * (self.pos - goal) < 0:  # crossed the goal: settle on it
            self.pos = float(goal)
            self.vel = 0.0

    def load(self):
        if not self.torque():
            return 0
        mag = 15 + abs(self.accel) / 60.0 + abs(self.vel) / 40.0
        sign = -1 if (self.accel or self.vel) < 0 else 1
        return int(sign * min(1000.0, mag))

    def moving(self):
        if not self.torque():
            return 0
        if self.vel:
            return 1
        return 0 if self.mode() == 1 or abs(_unsm(self._get16(42), 15) - self.pos) < 1 else 1

    def _refresh(self):
        t = self.t
        self._set16(56, _sm(int(self.pos + 0.5) % 4096 if self.mode() == 1 else self.pos, 15))
        self._set16(58, _sm(self.vel, 15))
        load = self.load()
        self._set16(60, _sm(load, 10))
        t[62] = 121 - abs(load) // 250     # 0.1 V: sags a little under load
        t[63] = int(self.temp)
        t[66] = self.moving()
        self._set16(69, _sm(abs(load) // 4 + (3 if self.torque() else 1), 15))

    # --- the control table ----------------------------------------------
    def read(self, addr, n):
        self._refresh()
        out = bytearray(n)
        for i in range(n):
            a = addr + i
            out[i] = self.t[a] if a < _TABLE else 0
        return bytes(out)

    def write(self, addr, data):
        t = self.t
        was_torque = t[40]
        for i in range(len(data)):
            a = addr + i
            v = data[i]
            if a < 5 or a >= 56 or a >= _TABLE:
                continue  # read-only
            if a < 40 and t[55]:
                continue  # EEPROM is locked: the write is ignored
            if a == 40:
                if v == 128:  # the present position becomes the middle (2048)
                    off = _unsm(self._get16(31), 11) + int(self.pos + 0.5) - 2048
                    off = max(-2047, min(2047, off))
                    self._set16(31, _sm(off, 11))
                    self.pos = 2048.0
                    self._set16(42, 2048)
                    continue
                v = 1 if v else 0
            if a == 5 and v > _MAX_ID:
                continue
            t[a] = v
        if addr <= 42 < addr + len(data) and not was_torque and t[40] == was_torque:
            t[40] = 1  # as on STS servos: a goal position write switches torque on
        if addr <= 33 < addr + len(data) and t[33] == 0:
            self._set16(42, int(self.pos + 0.5))  # back to servo mode: hold here


class _Rand:
    # xorshift32: deterministic faults on CPython and MicroPython alike
    def __init__(self, seed):
        self.x = (seed or 1) & 0xFFFFFFFF

    def next(self):
        x = self.x
        x ^= (x << 13) & 0xFFFFFFFF
        x ^= x >> 17
        x ^= (x << 5) & 0xFFFFFFFF
        self.x = x
        return x

    def unit(self):
        return self.next() / 4294967296.0


class VirtualBus:
    # Servos on one wire. feed(bytes) takes what the host sends and returns what
    # the servos answer; incomplete packets wait for more bytes.
    def __init__(self, ids=(1, 2, 3), clock=None, fault_rate=0.0, seed=1):
        self.clock = clock or _ticks_ms
        self.servos = {}
        for sid in ids:
            self.servos[sid] = Servo(sid)
        self.fault_rate = fault_rate
        self._rand = _Rand(seed)
        self._buf = b""
        self._last = self._fed = self.clock()
        self.received = []   # every valid instruction packet, newest last (bounded)
        self.faults = 0

    def servo(self, sid):
        return self.servos.get(sid)

    def advance(self):
        now = self.clock()
        ms = _ticks_diff(now, self._last)
        self._last = now
        if ms > 0:
            for s in self.servos.values():
                s.advance(min(ms, 60000))

    def feed(self, data):
        now = self.clock()
        if self._buf and _ticks_diff(now, self._fed) > _STALE_MS:
            self._buf = b""  # the sender gave up mid-packet (a tool closed the port)
        self._fed = now
        self._buf += bytes(data)
        out = b""
        while True:
            pkt = self._next_packet()
            if pkt is None:
                break
            out += self._fault(self.handle(pkt))
        return out

    def _next_packet(self):
        b = self._buf
        while True:
            i = b.find(b"\xff\xff")
            if i < 0:
                self._buf = b[-1:] if b[-1:] == b"\xff" else b""
                return None
            b = b[i:]
            if len(b) < 4:
                self._buf = b
                return None
            ln = b[3]
            if b[2] == 0xFF or ln < 2:
                b = b[1:]
                continue
            if len(b) < ln + 4:
                self._buf = b
                return None
            pkt = b[: ln + 4]
            if _checksum(pkt, 2, len(pkt) - 1) != pkt[-1]:
                b = b[1:]  # a corrupted request gets no answer
                continue
            self._buf = b[ln + 4:]
            self.received.append(pkt)
            if len(self.received) > 200:
                self.received = self.received[-100:]
            return pkt

    def _fault(self, reply):
        if not reply or self.fault_rate <= 0:
            return reply
        if self._rand.unit() >= self.fault_rate:
            return reply
        self.faults += 1
        if self._rand.next() & 1:
            return b""  # dropped
        b = bytearray(reply)
        i = 2 + self._rand.next() % (len(b) - 2)
        b[i] ^= 1 << (self._rand.next() % 8)
        return bytes(b)

    def handle(self, pkt):
        self.advance()
        sid, inst, params = pkt[2], pkt[4], pkt[5:-1]
        targets = sorted(self.servos) if sid == _BROADCAST else ([sid] if sid in self.servos else [])
        if inst == 0x82:  # SYNC_READ: answers in list order, absent ids skipped
            if len(params) < 2:
                return b""
            out = b""
            for x in params[2:]:
                s = self.servos.get(x)
                if s is not None:
                    out += packet(x, s.error, s.read(params[0], params[1]))
            return out
        if inst == 0x83:  # SYNC_WRITE: never answered
            if len(params) < 2 or params[1] == 0:
                return b""
            n = params[1]
            rows = params[2:]
            for k in range(0, len(rows) - n, n + 1):
                s = self.servos.get(rows[k])
                if s is not None:
                    s.write(params[0], rows[k + 1:k + 1 + n])
            self._rekey()
            return b""
        out = b""
        for x in targets:
            s = self.servos[x]
            data = b""
            if inst == 0x01:
                pass
            elif inst == 0x02 and len(params) == 2:
                data = s.read(params[0], params[1])
            elif inst == 0x03 and params:
                s.write(params[0], params[1:])
            elif inst == 0x04 and params:
                s.pending = (params[0], params[1:])
            elif inst == 0x05:
                if s.pending:
                    s.write(s.pending[0], s.pending[1])
                    s.pending = None
            else:
                continue  # unknown instruction: no answer
            if sid != _BROADCAST or inst in (0x01,):  # broadcast: only PING answers
                out += packet(x, s.error, data)
        self._rekey()
        return out

    def _rekey(self):
        # An ID write moves a servo; its answer above still came from the old id.
        for old in list(self.servos):
            s = self.servos[old]
            if s.id != old:
                del self.servos[old]
                if s.id in self.servos:  # one servo per id here: the write does not take
                    s.t[5] = old
                    self.servos[old] = s
                else:
                    self.servos[s.id] = s


class VirtualStream:
    # A UART-like end of the virtual bus: write(), any(), readinto(), read().
    # echo=True hears its own bytes as a one-wire half-duplex bus does.
    def __init__(self, bus, echo=False):
        self.bus = bus
        self.echo = echo
        self._rx = b""
        self._on_write = b""
        self.writes = 0

    def inject(self, data):
        self._rx += bytes(data)  # bytes already waiting (a stale reply)

    def inject_on_write(self, data):
        self._on_write += bytes(data)  # arrives with the next request, after the flush

    def write(self, buf):
        self.writes += 1
        buf = bytes(buf)
        if self.echo:
            self._rx += buf
        if self._on_write:
            self._rx += self._on_write
            self._on_write = b""
        self._rx += self.bus.feed(buf)
        return len(buf)

    def flush(self):
        pass

    def any(self):
        return len(self._rx)

    def read(self, n=-1):
        if not self._rx:
            return None
        if n < 0:
            n = len(self._rx)
        out, self._rx = self._rx[:n], self._rx[n:]
        return out

    def readinto(self, buf, n=-1):
        if n < 0:
            n = len(buf)
        data = self.read(n)
        if not data:
            return None
        buf[: len(data)] = data
        return len(data)
