# Runs inside the MicroPython VM (tests/vm/bench.mjs loads it, then awaits
# main()): heap taken after gc.collect() and import times, one
# "BENCH <json>" line per result.
# CONFIG (JSON) = {"mode": "modules" | "app" | "bare" | "import_time" | "upload",
#                  "modules": [names, dependencies first], "run_ms": n,
#                  "rom": from the ROM image, "qstrs": dump the qstr table
#                  (dump_qstrs; "dump": [modules] in mode "modules")}
import gc
import json
import sys
import time

sys.path[:0] = ["/proj/lib", "/proj/tools"]
cfg = json.loads(CONFIG)  # noqa: F821 (set by bench.mjs)
if cfg.get("rom"):
    # The modules in a ROM filesystem image: their bytecode runs in place, as
    # a frozen image's does in flash. The image itself is not counted.
    import vfs

    with open("/proj/app.romfs", "rb") as f:
        _IMAGE = f.read()
    vfs.mount(vfs.VfsRom(_IMAGE), "/rom")
    sys.path[0] = "/rom"


async def used():
    # Measured once the JavaScript event loop has turned: right after an
    # import, the VM's conservative scan of the WebAssembly stack still finds
    # the loader's buffers (~20 KiB for this package). A board's scan starts
    # at the live stack pointer and never sees them.
    # The VM's asyncio runs on JavaScript timers: every wakeup hands a Python
    # callback to JavaScript and gets a JavaScript timer back, each side
    # holding the other's object until both collectors have run in turn:
    # Python's frees the timer proxies, so JavaScript's can finalize the
    # callbacks, which frees them on the Python side. Three rounds
    # (JavaScript's collector alone left a few KiB for a few hundred wakeups
    # a second; a board's asyncio allocates nothing of the kind).
    import asyncio

    import js

    for _ in range(3):
        gc.collect()
        if hasattr(js, "gc"):
            js.gc()
        await asyncio.sleep_ms(10)
    gc.collect()
    gc.collect()
    return gc.mem_alloc()


def emit(**kw):
    print("BENCH " + json.dumps(kw))


def dump_qstrs(tag):
    # With cfg "qstrs" (a ROM image run of the heap bench): the dynamic qstrs
    # (the table's summary line and a "Q(name)" line each) and the modules
    # loaded from the image, for the host's frozen-image figure
    # (tools/bench/frozen_qstrs.py). What it allocates is garbage by the
    # next figure.
    if cfg.get("qstrs"):
        from micropython import qstr_info

        print("QSTRS " + tag)
        qstr_info(1)
        print("QSTRS end")
        emit(rom_files=tag, files=[m.__file__ for m in sys.modules.values()
                                   if getattr(m, "__file__", "").startswith("/rom/")])


async def per_module():
    # Dependencies first, so each delta is the module's own cost. The qstr
    # table's line follows each result: the host spreads the table's growth
    # (it doubles, landing on whichever module fills it) over all qstrs.
    from micropython import qstr_info

    qstr_info()
    for name in cfg["modules"]:
        before = await used()
        if name in cfg.get("dump", ()):
            dump_qstrs("before " + name)
        try:
            __import__(name)
        except ImportError as e:
            emit(module=name, skipped=str(e))
        else:
            emit(module=name, bytes=await used() - before)
        if name in cfg.get("dump", ()):
            dump_qstrs("after " + name)
        qstr_info()


def import_time():
    # The VM's ticks_us counts milliseconds; JavaScript's clock does better.
    from js import performance

    for name in cfg.get("untimed", ()):
        __import__(name)
    t0 = performance.now()
    done = []
    for name in cfg["modules"]:
        try:
            __import__(name)
            done.append(name)
        except ImportError:
            pass
    emit(import_us=int((performance.now() - t0) * 1000), modules=len(done))


async def bare():
    # The baseline: microdot and one trivial route, as tools/bench/bare_app.py.
    before = await used()
    from microdot import Microdot

    app = Microdot()

    @app.get("/motors")
    async def motors(req):
        return {"a": 0}

    emit(bare=await used() - before)
    return app


class _Writer:
    # Collects one response (the requests go through the server's own handler).
    def __init__(self):
        self.n = 0
        self.head = b""

    def get_extra_info(self, name):
        return ("127.0.0.1", 1234)

    async def awrite(self, b):
        if len(self.head) < 12:
            self.head += b[:12]
        self.n += len(b)

    async def aclose(self):
        pass

    def status(self):
        return int(self.head[9:12]) if self.head[9:12].isdigit() else None


# The WebSocket client sends RFC 6455's sample key (section 1.3 gives its
# accept value): the handshake hashes with hashlib.sha1, which a board's
# firmware has and this VM lacks, so for that key the RFC's digest stands
# in (simulator/sha1.py), in sys.modules before the app imports hashlib.
_WS_KEY = b"dGhlIHNhbXBsZSBub25jZQ=="


def _sha1_stand_in():
    from simulator import sha1

    sha1.install()


def _ws_frame(text):
    # One masked client text frame (mask 0: the payload as it is), then close.
    b = text.encode()
    return bytes((0x81, 0x80 | len(b), 0, 0, 0, 0)) + b + bytes((0x88, 0x80, 0, 0, 0, 0))


_TOKEN = "bench-token"
# Every feature once, through the entry points a client uses (the API
# reference's HTTP paths, the WebSocket, console lines), so the list names no
# module: (how, what, the status an HTTP request must get).
FEATURES = (
    ("http", "/motors?a=10&b=-10", 200), ("http", "/motor/a/20", 200), ("http", "/servo/90", 200),
    ("http", "/health", 200), ("http", "/config", 200), ("http", "/battery", 200), ("http", "/heartbeat", 200),
    ("http", "/st", 200), ("http", "/st/3", 200), ("http", "/st/2/pos/1500?speed=500", 200),
    ("http", "/st/all?1=1000&2=3000&speed=800", 200), ("http", "/st/1/torque/1", 200),
    ("http", "/st/3/ping", 200), ("http", "/st/scan?from=1&to=4", 200), ("http", "/st/telemetry", 200),
    ("http", "/st/3/setid/9", 200), ("http", "/st/9/setid/3", 200),
    ("http", "/settings", 200), ("http", "/settings?motor_timeout_ms=0", 200), ("http", "/", 200),
    ("http", "/ui", 200), ("http", "/ota", 200),
    ("http", "/nope", 404), ("http", "/motors?a=500", 400), ("http", "/servo/999", 400), ("http", "/st/99", 504),
    ("http", "/settings?api_token=" + _TOKEN, 200), ("http", "/state", 401), ("token", "/state", 200),
    ("token", "/settings?api_token=", 200),
    ("ws", '{"cmd": "motors", "a": 5, "b": 5, "id": 1}', 101),
    ("console", "help", None), ("console", "help st", None), ("console", "status", None),
    ("console", "st list", None), ("console", "st 3 state", None), ("console", "st 2 pos 2100", None),
    ("console", "get", None), ("console", "set motor_timeout_ms 0", None), ("console", "config", None),
    ("console", "battery", None), ("console", "version", None), ("console", "ota status", None),
    ("console", "foo", None), ("console", "m 500", None),
)


# A robot driven over HTTP (the REST API as scripts and phone apps use it):
# the motors, the PWM servo, ST3215 moves and reads, heartbeats and the state.
DRIVING = (
    ("http", "/motors?a=30&b=-30", 200), ("http", "/motor/b/40", 200), ("http", "/servo/45", 200),
    ("http", "/heartbeat", 200), ("http", "/state", 200), ("http", "/battery", 200),
    ("http", "/st/2/pos/1800?speed=600", 200), ("http", "/st/all?1=1200&2=2800", 200), ("http", "/st/3", 200),
    ("http", "/st/1/torque/1", 200), ("http", "/motors?a=0&b=0", 200),
)


class _Listener:
    # What asyncio.start_server returns here: no socket (the VM has no
    # network stack), it keeps the connection handler the app's server
    # passes, which the bench calls with in-memory streams.
    handler = None

    def __init__(self):
        import asyncio

        self._closed = asyncio.Event()

    def close(self):
        self._closed.set()

    async def wait_closed(self):
        await self._closed.wait()


def _listen():
    # -> the _Listener the app's own server start gets from asyncio.
    import asyncio

    listener = _Listener()

    async def start_server(handler, host, port, **kw):
        listener.handler = handler
        return listener

    asyncio.start_server = start_server
    return listener


async def _request(handler, head):
    # One connection through the server's handler, in a task of its own as
    # the server runs each (the VM's top-level coroutine cannot be woken by
    # asyncio.wait_for).
    import asyncio

    from microdot import AsyncBytesIO

    w = _Writer()
    await asyncio.create_task(handler(AsyncBytesIO(head), w))
    return w.status()


async def use_every_feature(handler, board, uses=FEATURES):
    # -> the requests that did not get the status expected.
    import asyncio

    wrong = []
    for how, what, want in uses:
        if how == "console":
            board.console_io.feed(what.encode() + b"\r")
            for _ in range(20):
                await asyncio.sleep_ms(10)
            board.console_io.take()
            continue
        if how == "ws":
            head = (b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                    b"Sec-WebSocket-Key: " + _WS_KEY + b"\r\nSec-WebSocket-Version: 13\r\n\r\n" + _ws_frame(what))
        else:
            auth = b"Authorization: Bearer " + _TOKEN.encode() + b"\r\n" if how == "token" else b""
            head = b"GET " + what.encode() + b" HTTP/1.1\r\nHost: x\r\n" + auth + b"\r\n"
        got = await _request(handler, head)
        if got != want:
            wrong.append("%s %s: %s, not %s" % (how, what, got, want))
    return wrong


async def _sample(run_ms, before, board, logs, served=None):
    # The median (and range) of the live heap every 100 ms while the tasks
    # run (what they hold in flight varies); with `served`, from when the
    # two first requests were answered.
    import asyncio

    t0 = time.ticks_ms()
    samples = []
    while time.ticks_diff(time.ticks_ms(), t0) < run_ms or not samples:
        await asyncio.sleep(0.1)
        if served is not None and len(served) < 2:
            if time.ticks_diff(time.ticks_ms(), t0) > 20000:
                return None
            continue
        # what the simulator keeps for the tests (console output, the log,
        # the virtual servos' record of packets) is not the app's
        if hasattr(board.console_io, "take"):
            board.console_io.take()
        del logs[:]
        del board.stbus.received[:]
        samples.append(await used() - before)
        if cfg.get("qstrs"):
            # the names interned by then (the host checks the table did not
            # grow while sampling: its figure subtracts the phase's last dump)
            from micropython import qstr_info

            qstr_info()
    samples.sort()
    return {"median": samples[len(samples) // 2], "low": samples[0], "high": samples[-1]}


async def whole_app():
    # The firmware's application on the simulated board, every task running,
    # its HTTP server started as on a board (the listening socket stood in
    # for) and two requests served: the heap after boot. Then (cfg
    # "features") every feature used once, and the heap again. The radio
    # stays WiFi (no aioble in the VM).
    import asyncio

    from simulator import board as simboard
    from simulator import stbus_model

    if cfg.get("timers"):
        # the soak's (tools/bench/soak_app.py, in its ROM image): asyncio's
        # wakeups make no proxies, which otherwise sit in the figure until
        # both collectors have run
        import soak_app

        soak_app._vm_turns(None)
    _sha1_stand_in()
    listener = _listen()
    board = simboard.SimBoard("/proj/state", servos=(1, 2, 3))
    board.factory_settings = {"radio_mode": "wifi", "wifi_ssid": "simulated"}
    board.stbus = stbus_model.VirtualBus((1, 2, 3), clock=board.clock.ticks_ms)
    board.console_io = simboard.SimUart0()
    logs = []
    # what the simulated board imported of the package (the board interface):
    # a board loads it too, so the host adds its import figure
    preloaded = [k for k in sys.modules if k.startswith("esp32motor")]
    # the cold parts the features load and release (esp32motor.release),
    # recorded for the notes: they are not in the heap after the features
    import esp32motor

    released = set()
    forget = esp32motor.release

    def recording(name):
        if name in sys.modules:
            released.add(name)
        forget(name)

    esp32motor.release = recording
    before = await used()
    dump_qstrs("before")
    from esp32motor import app as app_mod
    from esp32motor.safety import Boot

    boot = Boot(board.storage, logs.append)
    boot.start(board.reset_cause(), board.boot_button(app_mod.boot_config(board)))
    a = app_mod.App(board, log=logs.append)
    a.boot = boot
    served = []

    async def two_requests():
        while listener.handler is None:
            await asyncio.sleep_ms(10)
        for path in (b"/motors?a=10&b=-10", b"/state"):
            served.append(await _request(listener.handler, b"GET " + path + b" HTTP/1.1\r\nHost: x\r\n\r\n"))

    task = asyncio.create_task(a.run())
    client = asyncio.create_task(two_requests())
    run_ms = cfg.get("run_ms", 1500)
    heap = await _sample(run_ms, before, board, logs, served) or {}
    dump_qstrs("boot")
    client.cancel()
    out = {"preloaded": preloaded, "loaded": [k for k in sys.modules if k.startswith("esp32motor")],
           "app": heap.get("median"),
           "low": heap.get("low"), "high": heap.get("high"), "served": served}
    if cfg.get("driving") and heap and not task.done():
        # driven over HTTP first (cfg "driving"; not in a ROM image run,
        # whose qstr dumps are taken after boot and after the features only)
        out["wrong_driving"] = await use_every_feature(listener.handler, board, DRIVING)
        heap = await _sample(run_ms, before, board, logs)
        out["driving"] = heap["median"]
        out["driving_loaded"] = [k for k in sys.modules if k.startswith("esp32motor")]
    if cfg.get("features") and heap and not task.done():
        out["wrong"] = await use_every_feature(listener.handler, board)
        out["n_features"] = len(FEATURES)
        heap = await _sample(run_ms, before, board, logs)
        dump_qstrs("features")
        out["features"] = heap["median"]
        out["features_low"], out["features_high"] = heap["low"], heap["high"]
        out["features_loaded"] = [k for k in sys.modules if k.startswith("esp32motor")]
        out["released"] = sorted(released)
        if cfg.get("idle"):
            # and once the console has been idle as long as it waits before
            # letting its everyday parts go (console/session.py): what a
            # board holds at rest after use
            session = sys.modules.get("esp32motor.console.session")
            await asyncio.sleep_ms((session.IDLE_MS if session else 0) + 1000)
            heap = await _sample(run_ms, before, board, logs)
            out["idle"] = heap["median"]
            out["idle_loaded"] = [k for k in sys.modules if k.startswith("esp32motor")]
    out["failure"] = repr(a.failure) if a.failure else None
    emit(**out)
    a.stop("shutdown")
    await asyncio.sleep(0.05)
    a.shutdown()


class _Upload:
    # A client sending an update in 1 KiB pieces; every 32 pieces the live
    # heap is sampled (used(): after both collectors), so the peak is what
    # the board holds while it receives, not garbage waiting for collection.
    def __init__(self, head, chunks, n):
        self.parts = [head]
        self.chunks = chunks
        self.n = n
        self.count = 0
        self.peak = 0

    async def read(self, n=-1):
        if not self.parts:
            if not self.n:
                return b""
            self.n -= 1
            self.parts.append(self.chunks)
        b = self.parts.pop(0)
        if n > 0 and len(b) > n:
            self.parts.insert(0, b[n:])
            b = b[:n]
        self.count += 1
        if self.count % 32 == 0:
            self.peak = max(self.peak, await used())
        return b


async def upload():
    # A 256 KiB app bundle file and a 256 KiB firmware image through the
    # server's own handler on the simulated board: the heap the receiver
    # holds above the running app's, at its peak.
    import asyncio
    import hashlib

    from simulator import board as simboard
    from esp32motor import app as app_mod
    from esp32motor.ota.format import build, hexlify

    listener = _listen()
    board = simboard.SimBoard("/proj/state", servos=())
    a = app_mod.App(board, log=lambda *x: None)
    a.settings.update({"ota_key": "bench"})
    a.commands.reboot_hook = lambda why: None
    a.start_http()  # the app's own server start (the listening socket stood in for)
    while listener.handler is None:
        await asyncio.sleep_ms(10)
    board.app_flash()
    piece = bytes(range(256)) * 4
    n = cfg.get("kib", 256)
    h = hashlib.sha256()
    for _ in range(n):
        h.update(piece)
    digest = hexlify(h.digest())
    mpy = str(sys.implementation._mpy & 0xFF)
    small = b'VERSION = "9.0.0"\n'
    sd = hexlify(hashlib.sha256(small).digest())
    for kind in ("bundle", "firmware"):
        if kind == "bundle":
            entries = [("file", len(small), sd, "esp32motor/%s.py" % m) for m in ("__init__", "main", "app")]
            entries.append(("file", n * 1024, digest, "esp32motor/big.bin"))
            meta = {"kind": kind, "version": "9.0.0", "motor_mode": "four_motor", "mpy": mpy}
            first = small * 3
        else:
            # an app image's first bytes do not matter to the receiver's memory;
            # set_boot refuses this one after the whole image was taken
            entries = [("image", n * 1024, digest)]
            meta = {"kind": kind, "version": "9.0.0", "motor_mode": "four_motor"}
            first = b""
        head = build(b"bench", meta, entries) + first
        total = len(head) + n * 1024
        req = b"POST /ota/" + kind.encode() + b" HTTP/1.1\r\nContent-Length: " + str(total).encode() + b"\r\n\r\n"
        up = _Upload(req + head, piece, n)
        import esp32motor.ota.receive  # noqa: F401 (loaded first: its import is not the upload's)
        import esp32motor.ota.firmware  # noqa: F401

        base = await used()
        w = _Writer()
        await asyncio.create_task(listener.handler(up, w))
        emit(kind=kind, kib=n, peak=up.peak - base, answer=w.n, result=a.ota_last)


async def main():
    # bench.mjs awaits this after loading the file.
    mode = cfg["mode"]
    if mode == "upload":
        await upload()
    if mode == "modules":
        await per_module()
    elif mode == "import_time":
        import_time()
    elif mode == "bare":
        await bare()
    elif mode == "app":
        await whole_app()
