# Every input surface under random input (hypothesis): HTTP requests, BLE
# writes, console lines, ST3215 servo replies. For each: no exception
# escapes, the answer is the documented error, and a rejected input changes
# nothing. `make test` runs the fast profile; `make fuzz` 10 000 examples each.
import asyncio
import contextlib
import io
import json
import re

from hypothesis import given, strategies as st
from microdot import AsyncBytesIO

from esp32motor import ble, http
from esp32motor.console.session import Console
from esp32motor.errors import CommandError
from esp32motor.st3215.driver import Driver
from simulator.board import SimUart0
from helpers import make_app

LOOP = asyncio.new_event_loop()  # one loop for every example: the app's locks live on it
HTTP_STATUSES = (200, 400, 401, 404, 405, 409, 413, 502, 504)
ESCAPED = re.compile(r"Traceback|[A-Za-z]*(Error|Exception)\(")


def run(coro):
    return LOOP.run_until_complete(coro)


def with_bus(app):
    # The app's ST3215 wiring without the telemetry task, so every example
    # sees only its own transactions.
    bus, impl = app.board.st_bus(app.cfg)
    app.commands.st = Driver(bus, app.log)
    app.state.st_impl = impl
    run(app.commands.st_scan())
    return app


def fingerprint(app):
    # Everything an input could change: outputs, pins, settings (the
    # secret too), reboots, servo ids and registers.
    st = app.state
    vbus = app.board.stbus
    servos = []
    if vbus is not None:
        for sid in sorted(vbus.servos):
            s = vbus.servos[sid]
            servos.append((sid, s.torque(), bytes(s.read(42, 2)), bytes(s.read(33, 1))))
    return (list(st.motors), st.servo_angle, app.board.bank.applied, repr(sorted(app.board.pins.state.items())),
            repr(app.settings.public()), app.settings.get("wifi_password"), app.settings.get("api_token"),
            len(app.reboots), list(st.st_ids), servos)


def fresh(mode="four_motor", bus=False):
    app = make_app(mode)
    app.reboots = []
    app.commands.reboot_hook = app.reboots.append
    return with_bus(app) if bus else app


# --- HTTP --------------------------------------------------------------------------
class _Writer:
    def __init__(self):
        self.data = bytearray()

    def get_extra_info(self, name):
        return ("127.0.0.1", 1)

    async def awrite(self, b):
        self.data += b

    async def aclose(self):
        pass


_ROUTES = ("", "health", "config", "state", "battery", "settings", "heartbeat", "servo", "motors", "motor",
           "radio", "st", "ui", "ws", "nope")
_NAMES = ("a", "b", "c", "d", "e", "angle", "power", "token", "motor_timeout_ms", "hostname", "api_token",
          "watchdog_s", "low_battery_mv", "ble_disconnect_stop", "wifi_password", "timeout_ms", "from", "to",
          "speed", "acc", "1", "x")
_VALUES = st.one_of(
    st.sampled_from(("0", "5", "-5", "+5", "-0", "007", "100", "101", "-101", "180", "181", "1.5", "", "--5",
                     "1e2", "0x10", "%20", "%ff", "%", "99999999999999999999", "true", "robot", "abc", "s3cret"))
    , st.text(max_size=12))
_segment = st.one_of(st.sampled_from(("a", "b", "c", "x", "ble", "0", "90", "-50", "1", "pos", "torque", "ping",
                                      "setid", "scan", "all", "state")), _VALUES)
_path = st.one_of(
    st.builds(lambda r, segs: "/" + "/".join([r] + segs), st.sampled_from(_ROUTES), st.lists(_segment, max_size=3)),
    st.text(max_size=40).map(lambda t: "/" + t),
)
_query = st.lists(st.tuples(st.one_of(st.sampled_from(_NAMES), st.text(max_size=6)), _VALUES), max_size=4)
_method = st.one_of(st.sampled_from(("GET", "GET", "GET", "POST", "PUT", "DELETE", "HEAD", "OPTIONS", "PATCH")),
                    st.text(min_size=1, max_size=8))
_header = st.tuples(
    st.one_of(st.sampled_from(("Accept", "Authorization", "Content-Length", "Connection", "Upgrade", "Host",
                               "Sec-WebSocket-Key")), st.text(max_size=10)),
    st.one_of(st.sampled_from(("text/html", "Bearer s3cret", "Bearer nope", "0", "-1", "5", "99999999",
                               "websocket", "upgrade")), st.text(max_size=20)))


def _quote(t):
    out = ""
    for ch in t:
        if ch.isalnum() or ch in "-_.+%":
            out += ch
        else:
            out += "".join("%%%02X" % b for b in ch.encode())
    return out


def _request(method, path, query, headers, raw_tail):
    target = _quote(path).replace("%2F", "/")
    if query:
        target += "?" + "&".join("%s=%s" % (_quote(k), _quote(v)) for k, v in query)
    head = "%s %s HTTP/1.1\r\n" % (method, target)
    for k, v in headers:
        head += "%s: %s\r\n" % (k, v)
    return head.encode("utf-8", "surrogatepass") + b"\r\n" + raw_tail


def _answer(app, api, data):
    w = _Writer()
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(err):
        run(api.handle_request(AsyncBytesIO(data), w))
    assert not ESCAPED.search(err.getvalue()), err.getvalue()
    raw = bytes(w.data)
    if not raw:
        return None, None, None
    head, _, body = raw.partition(b"\r\n\r\n")
    lines = head.decode().split("\r\n")
    status = int(lines[0].split()[1])
    ctype = [ln.split(": ", 1)[1] for ln in lines[1:] if ln.lower().startswith("content-type:")]
    return status, (ctype[0] if ctype else ""), body


_HTTP = {}


def _http_app(token):
    if token not in _HTTP:
        app = fresh()
        if token:
            app.commands.set_setting("api_token", token)
        _HTTP[token] = (app, http.create_app(app))
    return _HTTP[token]


@given(method=_method, path=_path, query=_query, headers=st.lists(_header, max_size=4),
       tail=st.one_of(st.just(b""), st.binary(max_size=40)), token=st.sampled_from(("", "s3cret")))
def test_http_requests(method, path, query, headers, tail, token):
    app, api = _http_app(token)
    if any(k == "api_token" for k, _ in query):
        query = [(k, v) for k, v in query if k != "api_token"]  # keep the token under test
    before = fingerprint(app)
    status, ctype, body = _answer(app, api, _request(method, path, query, headers, tail))
    assert status is None or status in HTTP_STATUSES, (status, body)
    if status is None:
        assert fingerprint(app) == before  # dropped connection: nothing happened
        return
    if method == "HEAD" and not body:
        pass  # HEAD answers carry no body
    elif "json" in ctype:
        obj = json.loads(body)
        if status != 200:
            assert isinstance(obj.get("error"), str) and obj["error"], obj
    elif status != 200 or "html" not in ctype:
        raise AssertionError("non-JSON answer %s %r %r" % (status, ctype, body[:80]))
    if status != 200:
        assert fingerprint(app) == before, (status, body)
    if token and status not in (401, 400, 413) and status is not None:
        # Only /health (and head errors) get past a wrong or missing token.
        sent = [v for k, v in query if k == "token"] + [v[7:] for k, v in headers if k == "Authorization"]
        assert path in ("/health", "/ui") or "html" in ctype or "s3cret" in sent or status in (404, 405), (path, status)
    assert "hunter" not in body.decode("utf-8", "replace")


@given(data=st.binary(max_size=300))
def test_http_raw_bytes(data):
    app, api = _http_app("")
    before = fingerprint(app)
    status, ctype, body = _answer(app, api, data)
    assert status is None or status in HTTP_STATUSES
    if status not in (None, 200):
        assert fingerprint(app) == before


# --- BLE -----------------------------------------------------------------------------
_BLE = {}


def _ble(mode):
    if mode not in _BLE:
        app = fresh(mode, bus=True)
        app.commands.set_wifi("net", "hunter2-ble")
        _BLE[mode] = (app, ble.Gatt(app))
    return _BLE[mode]


_KEYS = tuple(c[0] for c in ble.CHARACTERISTICS)


def _ble_bytes(key):
    if key == ble.ST_CMD:
        # Mostly well-formed frames, so the opcodes are really exercised.
        return st.one_of(st.binary(max_size=120),
                         st.builds(lambda op, rest: bytes([op]) + rest, st.integers(0, 9), st.binary(min_size=5, max_size=5)))
    if key == ble.MOTORS:
        return st.one_of(st.binary(max_size=120), st.lists(st.integers(-128, 127), min_size=2, max_size=5)
                         .map(lambda v: bytes(x & 0xFF for x in v)))
    return st.binary(max_size=120)


@given(st.data())
def test_ble_writes(data):
    mode = data.draw(st.sampled_from(("four_motor", "two_motor")))
    key = data.draw(st.sampled_from(_KEYS))
    payload = data.draw(_ble_bytes(key))
    app, gatt = _ble(mode)
    before = fingerprint(app)
    n = len(app.logs)
    applied = run(gatt.write(key, payload, handle=0x10))
    new = app.logs[n:]
    assert not any(ESCAPED.search(line) for line in new), new
    assert not any("hunter2-ble" in line for line in new), new
    if not applied:
        assert len([l for l in new if "write rejected" in l or "write refused" in l or "write failed" in l]) == 1, new
        assert fingerprint(app) == before, (key, payload)
    for c in ble.CHARACTERISTICS:
        frame = gatt.read(c[0])
        assert isinstance(frame, bytes) and len(frame) == c[4]  # the table's value length


# --- console ---------------------------------------------------------------------------
_WORDS = ("m", "ma", "mb", "mc", "md", "servo", "wifi", "wi", "ble", "st", "get", "set", "help", "status",
          "battery", "config", "list", "scan", "all", "pos", "torque", "setid", "ping", "state", "speed", "acc",
          "motor_timeout_ms", "hostname", "api_token", "1", "2", "3", "50", "-5", "1.5", "1=100", "999", "")


@given(st.lists(st.one_of(
    st.lists(st.sampled_from(_WORDS), min_size=1, max_size=5).map(lambda w: " ".join(w).encode()),
    st.binary(max_size=80)), min_size=1, max_size=4))
def test_console_lines(lines):
    app = _console_app()
    app.uart = SimUart0(interactive=False)  # a pipe: one answer per line
    con = Console(app, app.uart)
    for line in lines:
        line = line.replace(b"\r", b"").replace(b"\n", b"")
        if line.split()[:1] == [b"reboot"]:
            continue
        before = fingerprint(app)
        app.uart.take()
        run(con.feed(line + b"\n"))
        out = app.uart.take()
        assert out.endswith("\n") or out == "", out
        assert not ESCAPED.search(out), out
        if out.startswith("error:"):
            assert out.count("\n") == 1, out
            assert fingerprint(app) == before, (line, out)


@given(st.binary(max_size=200))
def test_console_raw_bytes(data):
    # Bytes as a terminal could send them: escapes, backspaces, NULs, CR/LF.
    app = _console_app()
    app.uart = SimUart0(interactive=True)
    con = Console(app, app.uart)
    run(con.feed(data))
    run(con.feed(b"\x15\n"))  # whatever is left ends here
    assert not ESCAPED.search(bytes(app.uart.out).decode("utf-8", "replace"))


_CONSOLE = []


def _console_app():
    if not _CONSOLE:
        app = fresh("two_motor", bus=True)
        _CONSOLE.append(app)
    return _CONSOLE[0]


# --- ST3215 servo replies ----------------------------------------------------------------
class FaultStream:
    # Wraps the virtual bus's stream: each transaction's reply is delivered,
    # dropped, truncated, corrupted, prefixed with garbage, or held back and
    # delivered late (with the next request), as hypothesis chooses.
    def __init__(self, inner, faults):
        self.inner = inner
        self.faults = list(faults)
        self.late = b""

    def write(self, buf):
        self.inner.write(buf)
        reply = self.inner.read() or b""
        kind, arg = self.faults.pop(0) if self.faults else ("ok", 0)
        out = self.late
        self.late = b""
        if kind == "drop":
            reply = b""
        elif kind == "cut" and reply:
            reply = reply[: arg % len(reply)]
        elif kind == "flip" and reply:
            i = arg % len(reply)
            reply = reply[:i] + bytes([reply[i] ^ (1 + (arg >> 8) % 255)]) + reply[i + 1:]
        elif kind == "garbage":
            reply = bytes([(arg >> s) & 0xFF for s in (0, 8, 16)]) + reply
        elif kind == "late":
            self.late, reply = reply, b""
        self._rx = out + reply
        return len(buf)

    _rx = b""

    def flush(self):
        pass

    def any(self):
        return len(self._rx)

    def readinto(self, buf, n=-1):
        if not self._rx:
            return None
        n = len(buf) if n < 0 else n
        data, self._rx = self._rx[:n], self._rx[n:]
        buf[: len(data)] = data
        return len(data)


_fault = st.tuples(st.sampled_from(("ok", "ok", "drop", "cut", "flip", "garbage", "late")), st.integers(0, 1 << 24))


@given(faults=st.lists(_fault, max_size=8), op=st.sampled_from(("ping", "state", "move", "torque")),
       sid=st.sampled_from((1, 2, 3, 7)))
def test_servo_replies(faults, op, sid):
    from esp32motor.st3215.bus import Bus
    from simulator.stbus_model import VirtualBus, VirtualStream

    vbus = VirtualBus((1, 2, 3))
    drv = Driver(Bus(FaultStream(VirtualStream(vbus), faults), timeout_us=2000), log=lambda *a: None)
    truth = vbus.servos.get(sid)
    try:
        if op == "ping":
            assert run(drv.ping(sid)) == 0
        elif op == "state":
            d = run(drv.state(sid))
            assert d["position"] == int.from_bytes(bytes(truth.read(56, 2)), "little") & 0x7FFF
            assert d["voltage"] == truth.read(62, 1)[0]
        elif op == "move":
            assert run(drv.move(sid, 1000, 500, 20)) == 0
        else:
            assert run(drv.torque(sid, False)) in (0, None)
        assert truth is not None  # an absent id never answers
    except CommandError as e:
        assert e.status in (502, 504), e.message
        assert ("id %d" % sid) in e.message
        if truth is None and not any(k == "garbage" for k, _ in faults):
            assert e.status == 504  # silence is "no reply"; line noise is a bad reply
    s = drv.stats
    assert s["timeouts"] + s["bad_replies"] <= s["transactions"]


# --- WebSocket frames (issue 20) ------------------------------------------
# Any opcode, masked or not, RSV bits, any length, as one message or a
# fragmented one, split at every byte boundary: the reader's verdict (the
# messages, then the close code or the end of the stream) never depends on
# how TCP cut the bytes, and follows RFC 6455.
from esp32motor.http import ws_frames as wf  # noqa: E402
from helpers import ws_frame  # noqa: E402

_frame = st.builds(
    lambda op, payload, fin, masked, rsv: ws_frame(op, payload, fin=fin, masked=masked, rsv=rsv),
    st.integers(0, 15), st.binary(max_size=140) | st.just(b"x" * 513), st.booleans(),
    st.booleans() | st.just(True), st.sampled_from((0, 0, 0, 0x40, 0x20, 0x10)))


async def _verdict(chunks):
    # Feed the chunks into a real asyncio stream: -> (messages, code or "eof", pongs)
    r = asyncio.StreamReader()

    class W:
        out = []

        async def awrite(self, b):
            W.out.append(bytes(b))

    conn = wf.Conn(r, W())
    got = []

    async def feed():
        for c in chunks:
            r.feed_data(c)
            await asyncio.sleep(0)
        r.feed_eof()

    f = asyncio.ensure_future(feed())
    try:
        while True:
            m = await conn.receive()
            if m is not None:
                got.append(m)
    except wf.Closed as e:
        end = e.code
    except asyncio.IncompleteReadError:
        end = "eof"
    await f
    return got, end, W.out


_RESERVED = (3, 4, 5, 6, 7, 11, 12, 13, 14, 15)


def _first_verdict(frame):
    # What RFC 6455 says of a frame from its first two bytes alone, or None.
    b0, b1 = frame[0], frame[1]
    op = b0 & 15
    if b0 & 0x70 or op in _RESERVED or not b1 & 0x80:
        return 1002  # RSV without an extension, a reserved opcode, unmasked
    if op >= 8 and (not b0 & 0x80 or b1 & 0x7F > 125):
        return 1002  # a fragmented or long control frame
    if op == 2:
        return 1003  # binary where text is expected
    return None


@given(st.lists(_frame, min_size=1, max_size=4))
def test_ws_frames_split_anywhere(frames):
    data = b"".join(frames)
    whole = run(_verdict([data]))
    first = _first_verdict(frames[0])
    if first is not None:
        assert whole == ([], first, []), (frames, whole)  # failed before running anything
    for i in range(1, len(data)):  # every byte boundary
        assert run(_verdict([data[:i], data[i:]])) == whole, i
    assert run(_verdict([data[i:i + 1] for i in range(len(data))])) == whole  # a byte per segment


def test_ws_every_opcode_masked_and_not_at_every_split():
    for op in range(16):
        for masked in (True, False):
            data = ws_frame(op, b'{"cmd": "state"}', masked=masked)
            whole = run(_verdict([data]))
            if not masked or op == 0 or op in _RESERVED:
                want = 1002
            elif op == 2:
                want = 1003
            elif op == 8:
                want = 1002  # b'{"' is no valid close code
            else:
                want = "eof"
            assert whole[1] == want, (op, masked, whole)
            if op == 1 and masked:
                assert whole[0] == [b'{"cmd": "state"}']
            for i in range(1, len(data)):
                assert run(_verdict([data[:i], data[i:]])) == whole, (op, masked, i)
