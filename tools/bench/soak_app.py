# The soak, run inside MicroPython (the WebAssembly VM through
# tests/vm/bench.mjs and vm_soak.py, or the unix port through unix_soak.py):
# the whole application on the simulated board with 16 virtual servos,
# driven by clients the way a robot uses it, at the board's heap size.
# tools/bench/soak.py starts it and reads its "SOAK <json>" line.
#   config = {"ops": n, "state": dir, "runtime": bytes, "first_area": bytes,
#             "gc_js_ms": n (VM), "collect_ms": n (unix port), "probe": bool}
# The clients talk to the application's own entry points, as the board's
# network stack and radios would: HTTP and the WebSocket through the server's
# handle_request (microdot's per-connection call) on in-memory streams, the
# console through its UART, BLE through the stack-independent GATT service.
# Phases: boot, warm-up (every kind of operation twice, so every module
# loaded on first use is in), the first half, a reboot (as the console's
# `reboot`), a warm-up again, the second half, idle. Heap: the total (it
# grows on demand in the VM), the live heap just after each collection (its
# peak, and the least free then), and the live heap after collecting at the
# ends of each half (a leak shows as growth over both halves).
import asyncio
import gc
import json
import sys

try:
    import js  # the WebAssembly VM: JavaScript's collector frees the timers' proxies

    _JS_GC = getattr(js, "gc", None)
except ImportError:
    js = None
    _JS_GC = None

try:
    from time import ticks_diff, ticks_ms
except ImportError:  # CPython (a quick run of the harness itself)
    import time

    def ticks_ms():
        return int(time.monotonic() * 1000)

    def ticks_diff(a, b):
        return a - b

cfg = {}  # main's configuration


def _pause():
    # a zero sleep as MicroPython's streams take one (CPython: the bench
    # imports the connections from here)
    return asyncio.sleep_ms(0) if hasattr(asyncio, "sleep_ms") else asyncio.sleep(0)

SERVOS = tuple(range(1, 17))
WS_MS = 20  # the WebSocket client drives at 50 Hz
HTTP_MS = 10  # between one HTTP client's requests


def emit(**kw):
    print("SOAK " + json.dumps(kw))


# --- heap ---------------------------------------------------------------------
# With MICROPY_GC_SPLIT_HEAP_AUTO gc.mem_free() adds what the heap could
# still grow by: the webassembly port's gc_get_max_new_split(), 128 MiB
# (soak.py checks the total against mem_info's "GC: total" at the end). The
# unix port's heap is one fixed area.
_SPLIT = 128 * 1024 * 1024 if js is not None else 0


class Heap:
    # What the heap grew to (its total; the phase and the operations running
    # at each growth), the live heap at its highest (in use just after a
    # collection) and the least free then, each with its phase. The VM sees
    # its collections as they happen (_Timers); on the unix port the sampler
    # collects every collect_ms itself and prints mem_info() for its largest
    # free block (the host reads those lines).
    def __init__(self):
        self.phase = "boot"
        self.peak = 0
        self.peak_phase = None
        self.min_free = None
        self.min_free_phase = None
        self.by_phase = {}
        self.samples = 0
        self.growth = []
        self.used = self.low = gc.mem_alloc()
        self.total = self.used + gc.mem_free() - _SPLIT
        self.collections = self.burst = 0
        self.live_peak = 0
        self.live_peak_phase = None
        self.live_peak_at = ()
        self.burst_at = ()
        self.last = {}  # client -> the operation it ran last
        self.running = True
        self.progress = None  # a function printing progress (config "progress": True)
        self.board = None

    def collected(self, used):
        # In use just after a collection: what was live then; its peak is
        # what the heap must hold, wherever the collections fall.
        self.collections += 1
        if self.phase == "boot":  # the first imports: the board loads those from flash
            return
        if used > self.live_peak:
            self.live_peak = used
            self.live_peak_phase = self.phase
            self.live_peak_at = tuple(self.last.values())
        free = self.total - used
        if self.min_free is None or free < self.min_free:
            self.min_free = free
            self.min_free_phase = self.phase

    def set(self, phase):
        self.phase = phase
        print("SOAKPHASE " + phase)

    def sample(self):
        free = gc.mem_free() - _SPLIT
        used = gc.mem_alloc()
        self.total = total = used + free
        if used < self.used:  # collected since the last sample
            self.low = used
        elif used - self.low > self.burst:
            self.burst = used - self.low  # the most allocated between two collections
            self.burst_at = (self.phase,) + tuple(self.last.values())
        self.used = used
        self.samples += 1
        if total > self.peak:
            if len(self.growth) < 10:  # when it grew, how much was in use, what ran last
                self.growth.append((self.phase, total, used, tuple(self.last.values())))
            self.peak = total
            self.peak_phase = self.phase
        p = self.by_phase.get(self.phase)
        if p is None or total > p:
            self.by_phase[self.phase] = total

    async def run(self):
        t_js = t_gc = t_prog = ticks_ms()
        every = cfg.get("collect_ms", 100)
        while self.running:
            if ticks_diff(ticks_ms(), t_prog) >= 1000:
                if self.progress:
                    self.progress()
                if self.board is not None:
                    # the simulator's record of packets, kept for the tests, is not the app's
                    del self.board.stbus.received[:]
                t_prog = ticks_ms()
            self.sample()
            now = ticks_ms()
            if _JS_GC is not None and ticks_diff(now, t_js) >= cfg.get("gc_js_ms", 250):
                _JS_GC()  # as the heap bench: a board's asyncio holds no such objects
                t_js = now
            if js is None and ticks_diff(now, t_gc) >= every:
                gc.collect()
                self.collected(gc.mem_alloc())
                import micropython

                print("SOAKPHASE " + self.phase)
                print("SOAKLAST " + " | ".join(str(v) for v in self.last.values()))
                micropython.mem_info()  # the host reads "max free sz", the largest free block
                t_gc = now
            await asyncio.sleep_ms(5)


async def settled(board, n=10):
    # The least of n readings 100 ms apart: what a request or a push holds in
    # flight, and what the VM's conservative scan of its stack happens to
    # keep, come and go; what the app keeps stays in every reading.
    low = None
    for _ in range(n):
        await asyncio.sleep_ms(100)
        v = await live(board)
        low = v if low is None else min(low, v)
    return low


async def live(board=None):
    # The heap in use once both collectors ran (see vm_heap.used); the
    # simulator's records (packets, replayed replies) dropped first.
    if board is not None:
        del board.stbus.received[:]
        if board.stbus_stream is not None:
            board.stbus_stream.replies = {}
    for _ in range(3):
        gc.collect()
        if _JS_GC is not None:
            _JS_GC()
        await asyncio.sleep_ms(10)
    gc.collect()
    gc.collect()
    return gc.mem_alloc()


def _websocket_hash():
    # The handshake's SHA-1, which the WebAssembly VM lacks: its stand-in
    # for the sample key the WebSocket client sends (simulator/sha1.py).
    from simulator import sha1

    sha1.install()


# --- in-memory connections ---------------------------------------------------------
class Pipe:
    # The server's side of a client connection: what the client sent, read
    # as an asyncio stream is.
    def __init__(self, data=b""):
        self.buf = bytearray(data)
        self.eof = False
        self.ev = asyncio.Event()

    def feed(self, data):
        self.buf += data
        self.ev.set()

    async def drained(self, ms=2000):
        # Until the server has read all that was sent (at most ms): a client
        # that runs ahead of a slow runtime would queue its frames here, in
        # the heap, where a board's TCP window holds them outside it.
        t0 = ticks_ms()
        while self.buf and ticks_diff(ticks_ms(), t0) < ms:
            await asyncio.sleep_ms(2)

    def close(self):
        self.eof = True
        self.ev.set()

    async def _wait(self, n):
        # MicroPython's Stream waits on the poller before every read, so a
        # request's handling suspends at each read and write as on a board
        await _pause()
        while len(self.buf) < n and not self.eof:
            self.ev.clear()
            await self.ev.wait()

    async def read(self, n=-1):
        await self._wait(1)
        if n < 0 or n > len(self.buf):
            n = len(self.buf)
        b = bytes(self.buf[:n])
        self.buf = self.buf[n:]
        return b

    async def readexactly(self, n):
        await self._wait(n)
        if len(self.buf) < n:
            raise EOFError
        return await self.read(n)

    async def readline(self):
        await _pause()
        while b"\n" not in self.buf and not self.eof:
            self.ev.clear()
            await self.ev.wait()
        i = self.buf.find(b"\n")
        return await self.read(i + 1 if i >= 0 else -1)


class Sink:
    # The server's writer: keeps the status code, counts the bytes; with ws
    # set, splits what follows the 101 head into WebSocket messages.
    def __init__(self, ws=None):
        self.status = None
        self.n = 0
        self.ws = ws
        self.rest = b""
        self.closed = False

    def get_extra_info(self, name):
        return ("127.0.0.1", 40000)

    async def awrite(self, data):
        if isinstance(data, str):
            data = data.encode()
        self.n += len(data)
        await _pause()  # as Stream.drain() does after every write
        if self.status is None:
            self.status = int(data[9:12])
            self.head = data[-4:] != b"\r\n\r\n"  # the head's lines follow in later writes
            return
        if self.head:
            self.head = not data.endswith(b"\r\n\r\n")
            return
        if self.ws is not None and self.status == 101:
            self.rest += data
            while len(self.rest) >= 2:
                n = self.rest[1] & 0x7F
                h = 2
                if n == 126:
                    if len(self.rest) < 4:
                        return
                    n = self.rest[2] << 8 | self.rest[3]
                    h = 4
                if len(self.rest) < h + n:
                    return
                self.ws(self.rest[0] & 0x0F, self.rest[h:h + n])
                self.rest = self.rest[h + n:]

    def close(self):
        self.closed = True

    async def aclose(self):
        self.closed = True


def ws_frame(text, opcode=0x81):
    # A client's frame: masked (zero key, so the payload reads as sent)
    b = text.encode()
    n = len(b)
    head = bytes((opcode, 0x80 | n)) if n < 126 else bytes((opcode, 0xFE, n >> 8, n & 0xFF))
    return head + b"\x00\x00\x00\x00" + b


class ConsoleIO:
    # UART0 for the console: lines in, the firmware's output scanned for
    # faults and dropped.
    interactive = True

    def __init__(self, stats):
        self.inb = bytearray()
        self.i = 0
        self.stats = stats

    def feed(self, line):
        if self.i >= len(self.inb):
            self.inb = bytearray()
            self.i = 0
        self.inb += line

    async def drained(self, ms=2000):
        # Until the console has read the last line (at most ms): a board's
        # UART ring is a fixed buffer outside the heap.
        t0 = ticks_ms()
        while self.i < len(self.inb) and ticks_diff(ticks_ms(), t0) < ms:
            await asyncio.sleep_ms(2)

    def getc(self):
        if self.i < len(self.inb):
            c = self.inb[self.i]
            self.i += 1
            return c
        return None

    def write(self, data):
        if b"MemoryError" in data or b"command failed" in data:
            self.stats.fault("console: " + bytes(data).decode())
        self.stats.console_bytes += len(data)


def replaying_stream(base):
    # The servo bus's UART for the soak: the virtual servos (stbus_model)
    # answer each distinct request once and their answer is replayed after
    # (a SYNC_READ's is refreshed every 20th read, so telemetry follows the
    # moves). The model computes in Python with floats on the runtime's own
    # core, 12-15 KB of garbage per request in the VM, where a real servo
    # answers on its own CPU; the driver's work is the same either way (as
    # the bus benchmark's replay, tools/bench/cases.py).
    class Stream(base):
        def __init__(self, bus, echo=False):
            base.__init__(self, bus, echo)
            self.replies = {}
            self.reads = 0

        def write(self, buf):
            if self.echo:
                return base.write(self, buf)
            key = bytes(buf)
            r = self.replies.get(key)
            if key[4:5] == b"\x82":
                self.reads += 1
                if self.reads % 20 == 0:
                    r = None
            if r is None:
                if len(self.replies) > 64:  # bounded: moves to ever new positions
                    self.replies = {}
                r = self.replies[key] = self.bus.feed(key)
            self._rx += r
            return len(buf)

    return Stream


# --- the workload ---------------------------------------------------------------------
_HTTP = (
    # (request path, expected status); every endpoint family, refusals, the page
    ("/health", 200), ("/config", 200), ("/battery", 200), ("/state", 200),
    ("/motors?a=20&b=-20", 200), ("/motor/a/30", 200), ("/motor/b?power=-30", 200),
    ("/servo/90", 200), ("/servo?angle=45", 200), ("/heartbeat", (200, 409)),  # 409: the WebSocket holds control
    ("/st", 200), ("/st/3", 200), ("/st/2/pos/1500?speed=500", 200),
    ("/st/all?1=1000&2=3000&speed=800", 200), ("/st/1/torque/1", 200), ("/st/torque/1", 200),
    ("/st/4/ping", 200), ("/st/telemetry", 200), ("/settings", 200), ("/", 200),
    ("/motor/x/5", 400), ("/motors?a=500", 400), ("/servo/999", 400), ("/nope", 404),
    ("/st/99", 504), ("/motors?a=1&a=2", 400), ("/st/1/pos/9999", 400),
)
_HTTP_RARE = (
    ("PAGE /", 200), ("PAGE /ui", 200), ("POST /motors?a=5", 405), ("HEAD /health", 405),
    ("RAW GET /%zz?x=%zz HTTP/1.1", 400), ("RAW GET /\r\n", 400), ("BIG /health", 400),
    ("/st/scan?from=1&to=18", 200), ("/settings?motor_timeout_ms=", 200, (0, 2000, 5000)),
    ("/st/telemetry?hz=", 200, (20, 10, 25)), ("/settings?low_battery_mv=", 200, (9600, 9000)),
)
# The oversized requests, made at import with the rest of the harness: a
# client's copy of what it sends is not the board's heap.
_BIG = dict((t[0], ("GET %s HTTP/1.1\r\nHost: 192.168.4.1\r\nX-Pad: " % t[0][4:]).encode() + b"x" * 2100 + b"\r\n\r\n")
            for t in _HTTP_RARE if t[0].startswith("BIG "))
_CONSOLE = (
    b"help", b"status", b"st list", b"st 3 state", b"st 5 pos 2100", b"st all 1=100 2=200 speed 900",
    b"st telemetry", b"battery", b"config", b"m 0", b"ma 10", b"servo 30", b"get",
    b"set motor_timeout_ms 0", b"st 6 ping", b"st torque 1", b"foo", b"m 500", b"help st",
)
_BLE = (
    ("w", "motors", b"\x0a\xf6\x00\x00"), ("r", "motors", None), ("r", "battery", None),
    ("w", "st_cmd", b"\x05\x01\x00\x00\x00\x00"), ("r", "st_state", None), ("r", "st_list", None),
    ("w", "st_cmd", b"\x01\x02\xd0\x07\xe8\x03"), ("w", "st_cmd", b"\x04\x03\x00\x00\x00\x00"),
    ("w", "motors", b"\x01"), ("w", "battery", b"\x00"), ("w", "st_cmd", b"\x01\x02"),
)


class Stats:
    def __init__(self):
        self.ops = {"http": 0, "ws": 0, "console": 0, "ble": 0}
        self.unexpected = []  # (what, got, wanted): a refusal where none was due, or none where one was
        self.faults = []
        self.pushes = 0
        self.replies = 0
        self.console_bytes = 0
        self.statuses = {}

    def fault(self, what):
        if len(self.faults) < 20:
            self.faults.append(what)

    def total(self):
        n = 0
        for v in self.ops.values():
            n += v
        return n


class Workload:
    def __init__(self, board, stats, heap):
        self.board = board
        self.stats = stats
        self.heap = heap
        self.n = 0  # operation counter (drives the rotation)

    def attach(self, app):
        from esp32motor import ble, http

        self.app = app
        self.api = http.create_app(app)
        app.api = self.api
        self.gatt = ble.Gatt(app)
        self.notified = 0

        def update(key, frame, notify):
            self.notified += 1

        self.gatt.update = update

    def detach(self):
        self.gatt.close()

    async def http(self, spec, want, values=None):
        # One request through the server's own handler, as a client sends it.
        s = self.stats
        if values:  # a settings change: the next value in turn
            spec += str(values[self.n % len(values)])
        path = spec
        method = "GET"
        extra = b""
        raw = None
        if spec.startswith("PAGE "):
            path = spec[5:]
            extra = b"Accept: text/html,application/xhtml+xml,*/*;q=0.8\r\n"
        elif spec.startswith("RAW "):
            raw = spec[4:].encode() + b"\r\n"
        elif spec.startswith("BIG "):
            raw = _BIG[spec]
        elif " " in spec:
            method, path = spec.split(" ", 1)
        if raw is None:
            raw = (method + " " + path + " HTTP/1.1\r\nHost: 192.168.4.1\r\n").encode() + extra + b"\r\n"
        conn = Pipe(raw)
        conn.close()
        sink = Sink()
        await self.api.handle_request(conn, sink)
        s.ops["http"] += 1
        st = sink.status
        s.statuses[st] = s.statuses.get(st, 0) + 1
        if st != want and not (isinstance(want, tuple) and st in want):
            s.unexpected.append((spec, st, want))
        if st == 500 or st == 503:  # a fault or a refusal for lack of resources
            s.fault("http %s -> %d" % (spec, st))

    async def http_client(self, until):
        k = 0
        while self.stats.total() < until:
            if k % 9 == 8:
                t = _HTTP_RARE[k // 9 % len(_HTTP_RARE)]
            else:
                t = _HTTP[k % len(_HTTP)]
            k += 1
            self.n += 1
            self.heap.last["http"] = t[0]
            await self.http(*t)
            await turn()
            # paced, so the runtime has idle time: the VM collects only when
            # control goes back to JavaScript, which it does only when no
            # task is due (a board collects whenever an allocation needs it)
            await asyncio.sleep_ms(HTTP_MS)

    async def ws_client(self, until):
        s = self.stats
        conn = Pipe(b"GET /ws HTTP/1.1\r\nHost: 192.168.4.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                    b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")

        def got(opcode, payload):
            if b'"type": "state"' in payload:
                s.pushes += 1
            elif b'"type": "reply"' in payload or b'"type": "error"' in payload:
                s.replies += 1

        sink = Sink(got)
        server = asyncio.create_task(self.api.handle_request(conn, sink))
        k = 0
        t_next = ticks_ms()
        try:
            while s.total() < until:
                if k % 50 == 49:
                    msg = '{"cmd": "state"}'
                elif k % 10 == 9:
                    msg = '{"cmd": "heartbeat"}'
                elif k % 97 == 96:
                    msg = '{"cmd": "fly"}'
                elif k % 61 == 60:
                    msg = '{"cmd": "servo", "angle": %d}' % (k % 180)
                elif k % 251 == 250:
                    msg = '{"cmd": "st_telemetry", "hz": %d}' % (10 + k % 3 * 5)
                else:
                    v = k % 201 - 100
                    msg = '{"cmd": "motors", "a": %d, "b": %d, "id": %d}' % (v, -v, k)
                k += 1
                self.heap.last["ws"] = msg
                await conn.drained()
                conn.feed(ws_frame(msg))
                s.ops["ws"] += 1
                await turn()
                t_next += WS_MS
                wait = ticks_diff(t_next, ticks_ms())
                if wait < -200:  # fell behind (a slow runtime): do not burst to catch up
                    t_next = ticks_ms()
                await asyncio.sleep_ms(max(0, wait))
        finally:
            conn.feed(ws_frame("", 0x88))  # close
            conn.close()
            try:
                await asyncio.wait_for(server, 2)
            except Exception:
                server.cancel()
        if sink.status != 101:
            s.fault("ws handshake -> %r" % sink.status)

    async def console_client(self, io, until):
        k = 0
        while self.stats.total() < until:
            self.heap.last["console"] = _CONSOLE[k % len(_CONSOLE)]
            await io.drained()
            io.feed(_CONSOLE[k % len(_CONSOLE)] + b"\r")
            k += 1
            self.stats.ops["console"] += 1
            await turn()
            await asyncio.sleep_ms(25)

    async def ble_client(self, until):
        k = 0
        g = self.gatt
        while self.stats.total() < until:
            how, key, data = _BLE[k % len(_BLE)]
            self.heap.last["ble"] = key
            k += 1
            if how == "w":
                await g.write(key, data)
            else:
                g.read(key)
            self.stats.ops["ble"] += 1
            await turn()
            await asyncio.sleep_ms(20)

    async def round(self, io, until):
        on = cfg.get("clients", ("http", "ws", "console", "ble"))
        run = []
        if "http" in on:
            run.append(self.http_client(until))
        if "ws" in on:
            run.append(self.ws_client(until))
        if "console" in on:
            run.append(self.console_client(io, until))
        if "ble" in on:
            run.append(self.ble_client(until))
        await asyncio.gather(*run)


class _Timers:
    # The VM's asyncio sets a JavaScript timer for every wakeup of every task
    # (core._schedule_run_iter: js.setTimeout(_run_iter, dt)), and each call
    # hands JavaScript a new proxy of the Python function and takes back a
    # proxy of the timer: both stay in the heap, and in the VM's table of
    # proxies (a list that only grows), until JavaScript's collector has run
    # and then Python's. A board's asyncio allocates nothing per wakeup.
    # Here asyncio's two calls go to one JavaScript closure made once, which
    # takes only the delay: no proxy per wakeup (n counts them).
    # The VM collects as control returns to JavaScript, so the heap in use
    # when JavaScript next calls in is exactly what was live at that
    # collection: entered() keeps the highest such reading.
    def __init__(self, heap):
        import asyncio.core as core

        self.n = 0
        self.heap = heap
        self.out = None  # in use as the last call from JavaScript returned
        self._run_iter = core._run_iter
        self._set = js.eval(
            "(f) => { let t = null; const run = () => { t = null; f(); };"
            " return (dt) => { if (t !== null) clearTimeout(t); t = setTimeout(run, dt); }; }")(self.run)

    def entered(self):
        used = gc.mem_alloc()
        if self.out is not None and used < self.out and self.heap is not None:
            self.heap.collected(used)

    def run(self):
        self.entered()
        self._run_iter()
        self.out = gc.mem_alloc()

    def setTimeout(self, f, dt):  # noqa: N802 (the name asyncio calls)
        self.n += 1
        self._set(dt)

    def clearTimeout(self, t):  # noqa: N802
        pass


_turn_ev = None
_kick = None


def _vm_turns(heap):
    # turn(): the calling task waits until JavaScript's event loop has had
    # its turn, so the VM's pending collection runs (it collects only when
    # control returns to JavaScript, which its asyncio does only when no task
    # is due; a busy soak may go seconds without, and the heap grows instead
    # where a board would have collected). One closure, made once: a turn
    # allocates no proxy.
    global _turn_ev, _kick
    import asyncio.core as core

    timers = _Timers(heap)
    core.js = timers
    _turn_ev = asyncio.Event()

    def kicked():
        timers.entered()
        _turn_ev.set()
        timers.out = gc.mem_alloc()

    _kick = js.eval("(f) => () => setImmediate(f)")(kicked)
    return timers


async def turn():
    # After each operation of each client (cfg "turn_every" operations): a
    # board collects whenever an allocation needs it; the VM only here.
    if _kick is not None:
        _turn_ev.clear()
        _kick()
        await _turn_ev.wait()


def _collectable_yields():
    # The VM collects only when control returns to JavaScript, which its
    # asyncio does only when no task is due; a task yielding with sleep(0)
    # is always due, so a board's "collect when an allocation needs it"
    # never happens there and the heap grows instead (the boot scan alone
    # doubled it twice). Here a zero sleep waits 1 ms, which gives the VM
    # its turn; a board's sleep(0) needs none.
    sleep_ms = asyncio.sleep_ms

    def sleep(t):
        return sleep_ms(max(1, int(t * 1000)))

    asyncio.sleep = sleep
    asyncio.sleep_ms = lambda t: sleep_ms(max(1, t))


async def main(config):
    cfg.update(config)
    sys.path[:0] = cfg.get("paths", ())
    heap = Heap()
    timers = _vm_turns(heap) if js is not None and cfg.get("turns", 1) else None
    if js is not None and cfg.get("yield_ms", 1):
        _collectable_yields()
    from simulator import board as simboard
    from simulator import stbus_model

    stats = Stats()
    board = simboard.SimBoard(cfg.get("state", "/proj/state"), servos=SERVOS)
    # telemetry of the 16 servos at 20 Hz: the virtual servos answer in
    # Python on the runtime's own core (a real servo computes on its own), so
    # faster would leave the VM no idle time, and the VM collects only then
    board.factory_settings = {"radio_mode": "wifi", "wifi_ssid": "simulated", "st_telemetry_ms": 50}
    io = board.console_io = ConsoleIO(stats)
    heap.board = board
    board.stbus = stbus_model.VirtualBus(SERVOS, clock=board.clock.ticks_ms)
    stbus_model.VirtualStream = replaying_stream(stbus_model.VirtualStream)  # SimBoard.st_bus makes one
    # The virtual servos integrate their motion in floats every 5 ms of
    # simulated time (each float a heap object on MicroPython): 16 servos
    # refreshed once a second made ~100 KB of garbage in one go, the
    # simulator's, not the app's. Here they step once a second.
    stbus_model._STEP_MS = cfg.get("servo_step_ms", 1000)
    # the runtime, the harness and the simulated board with its 16 virtual
    # servos, before the app exists: base - runtime is what a board has not
    base = await live()
    if cfg.get("probe"):  # soak.py sizes the unix port's cap with it
        emit(base=base, runtime=cfg.get("runtime", 0))
        return
    sampler = asyncio.create_task(heap.run())

    def log(*a):
        line = " ".join([str(x) for x in a])
        if "MemoryError" in line or "task failed" in line:
            stats.fault(line)

    from esp32motor import app as app_mod
    from esp32motor.safety import Boot

    boot = Boot(board.storage, log)
    load = Workload(board, stats, heap)
    if cfg.get("progress"):
        heap.progress = lambda: print("SOAKPROGRESS %s %s peak %d" % (heap.phase, stats.ops, heap.peak))
    t0 = ticks_ms()
    total = cfg["ops"]
    boots = [0]

    async def start():
        boot.start(board.reset_cause(), board.boot_button(app_mod.boot_config(board)))
        a = app_mod.App(board, log=log)
        a.boot = boot
        a.start_http = lambda: a.booted("radio")  # the clients call the server's handle_request themselves
        boots[0] += 1
        task = asyncio.create_task(a.run())
        for _ in range(500):
            await asyncio.sleep_ms(10)
            if a.state.st_ids and a.state.st_telemetry:
                break
        if cfg.get("ratio"):
            # the unix port: its objects are larger by the ratio, so the app's
            # collection every GC_EVERY bytes comes as often as on a board
            gc.threshold(int(app_mod.GC_EVERY * cfg["ratio"]))
        load.attach(a)
        return a, task

    # Each life of the app runs in a coroutine of its own: a MicroPython
    # frame keeps what its value stack last held in slots above the top
    # (the collector scans them), so a long-lived frame that once held the
    # first app kept all of it alive after the reboot, 15-40 KB depending on
    # the path taken: the "leak" that varied from run to run. A board's
    # reboot is a reset; here the first life's frame is gone by then.
    async def warm(phase):
        # Every kind of operation twice: every module loaded on first use is
        # in, and what each life of the app makes once (the WebSocket's
        # session, the console's line editor, ...); then the live heap.
        heap.set(phase)
        await load.round(io, stats.total() + 2 * (len(_HTTP) + len(_HTTP_RARE) * 9 + len(_CONSOLE) + len(_BLE)))
        await asyncio.sleep_ms(300)
        return await settled(board)

    async def first_life():
        a, task = await start()
        r["after_start"] = await live(board)
        _websocket_hash()
        r["after_boot"] = await warm("warm-up")
        r["warm_ops"] = stats.total()
        heap.set("first half")
        await load.round(io, r["warm_ops"] + total // 2)
        r["before_reboot"] = await settled(board)
        heap.set("reboot")
        io.feed(b"reboot\r")
        stats.ops["console"] += 1
        reason = await task
        load.detach()
        a.shutdown(reason or "shutdown")
        boot.exited(False, 1000, None)
        board.reset()
        r["reboot"] = reason
        r["half_ops"] = stats.total()
        return _weak(a)

    async def second_life(gone):
        a, task = await start()
        r["after_reboot"] = await warm("warm-up again")
        r["warm_ops"] += stats.total() - r["half_ops"]
        heap.set("second half")
        await load.round(io, r["warm_ops"] + total)
        heap.set("idle")
        await asyncio.sleep_ms(4000)  # the last connections' ends, the VM's timers
        r["after"] = after = await settled(board)
        heap.sample()
        heap.running = False
        await sampler
        import micropython

        print("SOAKTOTAL %d" % (gc.mem_alloc() + gc.mem_free() - _SPLIT))
        micropython.mem_info()  # soak.py compares its "GC: total"
        hub = load.api.hub
        held = {"tasks": len(a._tasks), "ws_clients": len(hub.clients) if hub else 0,
                "conns": len(getattr(load.api, "conns", ())), "observers": len(a.state._observers)}
        secs = ticks_diff(ticks_ms(), t0) / 1000
        done = stats.total() - r["warm_ops"]
        emit(ops=done, by_kind=stats.ops, seconds=secs, ops_per_s=done / secs if secs else 0,
             base=base, runtime=cfg.get("runtime", 0), first_area=cfg.get("first_area"), live_peak=heap.live_peak,
             live_peak_phase=heap.live_peak_phase, live_peak_at=" | ".join([str(x) for x in heap.live_peak_at]),
             after_boot=r["after_boot"], after=after, before_reboot=r["before_reboot"], after_reboot=r["after_reboot"],
             # growth per operation shows in both halves; a stale value-stack slot the
             # conservative collector still scans holds a fixed amount in one of them
             # (the same workload read +2160 then +304, and -320 then +160)
             leak=min(r["before_reboot"] - r["after_boot"], after - r["after_reboot"]),
             first_app_freed=None if gone is None else gone() is None,
             peak_total=heap.peak, peak_phase=heap.peak_phase, peak_by_phase=heap.by_phase,
             collections=heap.collections, burst=heap.burst, burst_at=" | ".join([str(x) for x in heap.burst_at]),
             min_free=heap.min_free, min_free_phase=heap.min_free_phase, samples=heap.samples,
             growth=[(g[0], g[1], g[2], " | ".join([str(x) for x in g[3]])) for g in heap.growth],
             after_start=r["after_start"], wakeups=timers.n if timers else None,
             pushes=stats.pushes, ws_replies=stats.replies, ble_notifies=load.notified,
             telemetry_hz=a.state.st_hz, statuses=stats.statuses,
             unexpected=stats.unexpected[:10], n_unexpected=len(stats.unexpected),
             faults=stats.faults, failure=repr(a.failure) if a.failure else None,
             reboot=r["reboot"], boots=boots[0], held=held, st_errors=dict(a.state.st_errors))
        a.stop("shutdown")
        await task
        a.shutdown()

    r = {}
    await second_life(await first_life())


def _weak(o):
    # A weak reference where the runtime has them (the VM), else None.
    try:
        import weakref
    except ImportError:
        return None
    return weakref.ref(o)


if __name__ == "__main__":  # the unix port: micropython -X heapsize=N soak_app.py CONFIG
    asyncio.run(main(json.loads(sys.argv[1])))
