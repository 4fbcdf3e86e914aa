# REST API on microdot: URLs become command calls, results become the API
# reference's JSON. Validation is the command layer's; this file translates.
# Only what every request needs lives here; the rarely used routes are in
# http_st (/st...) and http_admin (/, /ui, /config, /settings, /radio/ble),
# the answers to refused requests in http_errors.
import asyncio
import json
import sys

from microdot import Microdot, Request, Response

from ..compat import const, in_order, obj, ordered, ticks_diff, ticks_ms
from ..errors import CommandError

# Limits, set deliberately: every endpoint is a short GET, so a request
# head is small and a body is never needed.
_HEAD_MAX = const(2048)            # request line + headers, bytes
_HEAD_TIMEOUT_S = const(10)       # a client that never finishes its head
Request.max_readline = _HEAD_MAX
Request.max_content_length = 256  # larger bodies: 413
Request.max_body_length = 256
_MAX_SOCKETS = const(8)           # client sockets at once: an ESP32 has 10 in all, one listens
_MICROPYTHON = sys.implementation.name == "micropython"
# The two update uploads (POST /ota/bundle, /ota/firmware) are the only
# bodies: streamed in pieces by ota/receive.py, up to an app partition and its head.
_UPLOADS = ("/ota/bundle", "/ota/firmware")
_UPLOAD_MAX = const(0x200000)
_DRAIN_MAX = const(131072)        # bytes a refusal reads and drops, at most
_DRAIN_IDLE_S = 0.2               # ... until the client has been quiet this long
_EDROP = const(104)  # a socket errno microdot mutes: it answers 400, no traceback
_JSON = "application/json"
_BATTERY = ("voltage", "voltage_mv", "percentage")  # the API reference's order
# A "|code text|" table: one string costs far less heap than a dict of strings.
_REASONS = ("|400 Bad Request|401 Unauthorized|403 Forbidden|404 Not Found|405 Method Not Allowed"
            "|408 Request Timeout|409 Conflict|411 Length Required|413 Payload Too Large"
            "|500 Internal Server Error|502 Bad Gateway|503 Service Unavailable|504 Gateway Timeout|")


def _text(table, status):
    # The text for status in a "|code text|" table, or None.
    i = table.find("|%d " % status)
    return None if i < 0 else table[i + 5:table.find("|", i + 1)]


def reply(obj, status=200, headers=None):
    h = {"Content-Type": _JSON}
    if headers:
        h.update(headers)
    return Response(json.dumps(obj), status, h, None if status == 200 else _text(_REASONS, status))


def arg(req, name):
    # One query parameter as text, or None; a repeated one cannot become a
    # single command argument.
    if name not in req.args:
        return None
    values = req.args.getlist(name)
    if len(values) != 1:
        raise CommandError("Parameter '%s' given more than once" % name)
    return values[0]


def who(req):
    # Plain HTTP has no connection from one request to the next, so the
    # client that holds motor control is its address, plus an optional
    # ?client=<name> for several programs on one machine (README "Who holds control").
    a = req.client_addr
    name = arg(req, "client")
    if name is not None and not 0 < len(name) <= 32:
        raise CommandError("client must be 1 to 32 characters")
    # a (host, port) tuple; a sockaddr's bytes on the unix port (the address at 4..8)
    ip = a[0] if isinstance(a, tuple) else bytes(a[4:8]) if a else ""
    return "http %s %s" % (ip, name) if name else "http %s" % (ip,)


async def drain(stream):
    # A refused request's unread bytes, read and dropped: closing a socket
    # with data still queued sends a reset, and the client can lose the
    # answer (MicroPython reads only what it is asked for). Bounded in bytes
    # and by the client's pauses, so no client can keep the task here.
    left = _DRAIN_MAX
    try:
        while left > 0:
            b = await asyncio.wait_for(stream.read(1024), _DRAIN_IDLE_S)
            if not b:
                return
            left -= len(b)
    except (asyncio.TimeoutError, OSError):
        pass


async def _run(req, **kw):
    # Every route runs through here (see Server.find_route): the routes every
    # front end uses are answered here, the others by their module's handler
    # (sync or async); a CommandError becomes its status and JSON.
    s = req.app
    c = s.cmd
    f = req.g.handler
    try:
        if f == "health":
            r = {"healthy": True}
        elif f == "state":
            r = c.snapshot()
        elif f == "battery":
            r = in_order(c.battery(), _BATTERY)
        elif f == "servo":
            r = {"angle": c.set_servo(kw.get("angle") or arg(req, "angle"))}
        elif f == "motors":  # only the given motors change, all at once; the others are null
            values = {}
            for m in s.ids:
                if m in req.args:
                    values[m] = arg(req, m)
            new = c.set_motors(values, True, who(req))
            r = ordered()  # a, b, c, d, as the API reference lists them
            for i, m in enumerate(s.ids):
                r[m] = new[i] if m in values else None
        elif f == "motor":
            m = kw["mid"]
            r = obj("motor", m, "power", c.set_motor(m, kw.get("power") or arg(req, "power"), who(req)))
        elif f == "heartbeat":
            r = c.heartbeat(arg(req, "timeout_ms"), who(req))
        else:
            # loaded on first use: the WebSocket (ws.py, ws_frames.py) and the rarely used routes (http_st ~1 KiB,
            # http_admin ~2.5 KiB)
            if f == "ws":
                from . import ws as m
            elif f == "st" or f[:3] == "st_":
                from . import st as m
            elif f[:3] == "ota":
                from . import ota as m  # updates over WiFi (ota/receive.py loads with the first)
            else:
                from . import setup as m
            r = getattr(m, f)(req, **kw)
            if hasattr(r, "send"):
                r = await r
    except CommandError as e:
        return reply({"error": e.message}, e.status)
    return reply(r) if isinstance(r, (dict, list)) else r


async def _close(w):
    # Closes a client socket, one that may already be reset; MicroPython's
    # Stream closes only in wait_closed().
    try:
        w.close()
        if _MICROPYTHON:
            await w.wait_closed()
    except Exception:
        pass


class _Head:
    # Wraps the client stream: reads the request head (and the body its
    # Content-Length announces) in bounded chunks (Server._sweep times both
    # out) and checks it parses before microdot sees it, so no client can
    # make the board buffer unbounded lines, run a request late or log a
    # traceback. After that, reads pass through (WebSocket frames).
    client = None  # the ws.Client once upgraded (Server._make_room)

    def __init__(self, stream):
        self.s = stream
        self.lines = None
        self.rest = b""
        self.t0 = ticks_ms()

    async def readline(self):
        # The first call reads and checks the whole head; past the head
        # microdot reads no line; none at all: an empty connection.
        if self.lines is None:
            try:
                await self._read_head()
            except OSError:
                await drain(self.s)  # what the refused client still sends
                raise
        return self.lines.pop(0) if self.lines else b""

    async def _read_head(self):
        # -> self.lines, or an OSError when the head is refused (_refuse).
        data = b""
        need = -1  # the head's length plus its body's, once the head is in
        while True:
            if need < 0:
                # the end of the head: just past its first blank line, or -1
                a, b = data.find(b"\r\n\r\n"), data.find(b"\n\n")
                a, b = a + 4 if a >= 0 else -1, b + 2 if b >= 0 else -1
                end = min(a, b) if a >= 0 and b >= 0 else max(a, b)
                if end > _HEAD_MAX or end < 0 and len(data) > _HEAD_MAX:
                    _refuse("Request head too large (max %d bytes)" % _HEAD_MAX)
                if end >= 0:
                    need = end + _check(data[:end])
            if len(data) >= need >= 0:
                break
            chunk = await self.s.read(512)
            if not chunk:
                if data:  # refused: microdot answers 400 with Server.bad_request
                    _refuse("Incomplete request")
                self.lines = []
                return
            data += chunk
        head, self.rest = data[:end], data[end:]
        self.lines = [ln + b"\n" for ln in head.split(b"\n")[:-1]]

    async def read(self, n=-1):
        if self.rest:
            if n < 0:
                n = len(self.rest)
            b, self.rest = self.rest[:n], self.rest[n:]
            return b
        return await self.s.read(n)

    async def readexactly(self, n):
        b = b""
        if self.rest:
            b, self.rest = self.rest[:n], self.rest[n:]
        if len(b) < n:
            b += await self.s.readexactly(n - len(b))
        return b


def _refuse(why):
    # microdot answers a request it cannot read with 400 and mutes this errno.
    Server.bad_request = why
    raise OSError(_EDROP, why)


def _check(head):
    # The steps of microdot's Request that can raise, so none can there, and
    # the strict rules (README "Limits"); each as cheap as it can be (this
    # runs on every request) -> the length of the body to wait for (0 when
    # microdot answers 413 without reading one).
    body = 0
    try:
        head.decode()  # microdot decodes every line ("\n" ends no UTF-8 sequence)
        lines = head.split(b"\n")
        line = lines[0].rstrip(b"\r").replace(b"\t", b" ")
        # ASCII only: microdot splits on any whitespace (U+2028, NBSP too)
        if not line or min(line) < 32 or max(line) > 126:
            raise ValueError
        method, url, version = line.split()
        if version != b"HTTP/1.1" and version != b"HTTP/1.0":
            _refuse("HTTP version must be HTTP/1.0 or HTTP/1.1")
        for ln in lines[1:]:
            i = ln.find(b":")
            if i < 0:
                if ln.strip():
                    raise ValueError
            elif i >= 14:
                name = ln[:i].decode().strip().lower()
                if name == "content-length":
                    v = ln[i + 1:].strip()
                    if not v.isdigit():  # int() would take "+5", " 1_0"
                        raise ValueError
                    body = int(v)
                elif name == "transfer-encoding":
                    _refuse("Transfer-Encoding is not supported (the API takes no body)")
        url = url.decode()
        if "?" in url and "%" in url:  # microdot's decoding fails only on a %-escape
            Request._parse_urlencoded(None, url.split("?", 1)[-1])
    except OSError:
        raise
    except Exception:
        _refuse("Malformed request")
    return body if body <= Request.max_body_length else 0


# The patterns, one text per number of segments (a path can only fit those
# with its own, so a request splits just one), each in microdot's order (the
# first that matches wins, so the literal /st routes come before /st/<sid>).
# A route's handler is named by its literal segments joined with "_" ("/" is
# index, /st/<sid>/pos/<pos> st_pos): _run answers the core routes itself;
# st* are in http_st, the others in http_admin.
_ROUTES = (
    "/ /ui /health /config /state /battery /servo /motors /settings /heartbeat /st /ws /ota",
    "/radio/ble /servo/<angle> /motor/<mid> /st/scan /st/all /st/telemetry /ota/bundle /ota/firmware /ota/rollback /st/<sid>",
    "/motor/<mid>/<power> /st/torque/<on> /st/<sid>/ping",
    "/st/<sid>/pos/<pos> /st/<sid>/torque/<on> /st/<sid>/setid/<new>",
)


class Server(Microdot):
    # microdot picks sync or async calling with inspect, which MicroPython's
    # inspect gets wrong for closures; so microdot only ever calls module
    # level coroutines here, and _run calls the routes. Routes are the
    # pattern texts of _ROUTES: microdot's table would hold a compiled regex
    # and segment dicts per route (~9 KiB for this API).
    bad_request = None  # why the last unparseable request was refused
    hub = None  # the ws.Hub, once a client asked for /ws: every open /ws socket

    def __init__(self, app):
        Microdot.__init__(self)
        self.app = app
        self.cmd = app.commands
        self.ids = list(app.state.motor_ids)
        self.options_handler = None  # OPTIONS is a method other than GET: 405
        self._conns = {}  # every open client connection (its _Head) -> its writer
        self._sweeper = None

    async def handle_request(self, reader, writer):
        head = _Head(reader)
        conns = self._conns
        if len(conns) >= _MAX_SOCKETS and not self._make_room():
            await _close(writer)  # every socket is answering a request: this one waits for none
            return
        conns[head] = writer
        head.task = asyncio.current_task()  # what _end_head cancels
        if self._sweeper is None:
            self._sweeper = asyncio.create_task(self._sweep())
        try:
            await Microdot.handle_request(self, head, writer)
        except Exception:  # a client that reset or vanished mid-answer: nothing to log
            await _close(writer)
        except asyncio.CancelledError:
            # the server stopping: the task ends here, not cancelled, so
            # CPython's stream callback logs no traceback for it
            await _close(writer)
        finally:
            conns.pop(head, None)

    def _make_room(self):
        # The socket cap is reached: the connection idle the longest goes
        # (one still in its head, or a WebSocket by its last frame); False
        # when every one is busy answering a request.
        now = ticks_ms()
        victim, age = None, -1
        for head in self._conns:
            c = head.client
            since = head.t0 if head.lines is None else c.rx_ms if c is not None else None
            if since is not None and ticks_diff(now, since) > age:
                victim, age = head, ticks_diff(now, since)
        if victim is None:
            return False
        if victim.client is not None:
            victim.client.kick(1001, "Too many connections: the longest idle one is closed")
        else:
            self._end_head(victim)
        return True

    def _end_head(self, head):
        # Ends a connection still in its head: its task is cancelled where it
        # waits for bytes and closes the socket itself (handle_request). A
        # close under a waiting read would leave MicroPython's reader polling
        # a closed socket forever, or failing with EBADF.
        del self._conns[head]
        head.task.cancel()

    async def _sweep(self):
        # An idle connection (a browser's spare preconnect, a stalled client,
        # a body that never comes) would hold one of the board's few sockets
        # forever: one task closes every connection whose head and body are
        # not in after _HEAD_TIMEOUT_S (a task per request would cost each
        # request its creation and cancel).
        conns = self._conns
        limit = int(_HEAD_TIMEOUT_S * 1000)
        try:
            while conns:
                await asyncio.sleep(min(1000, limit) / 1000)
                now = ticks_ms()
                for head in list(conns):
                    if head.lines is None and ticks_diff(now, head.t0) >= limit:
                        self._end_head(head)
        finally:
            self._sweeper = None  # the next request starts another

    def find_route(self, req):
        # The first pattern that fits, as microdot's regex for it would (a
        # <name> is one non-empty segment); the token is checked before any
        # route, so a refused request changes nothing.
        f = 404
        path = req.path
        parts = path.split("/")
        n = len(parts) - 1
        for p in (_ROUTES[n - 1] if 0 < n <= len(_ROUTES) else "").split():
            if "<" not in p:  # a literal pattern fits only its own path
                if p == path:
                    f = p[1:].replace("/", "_") or "index"
                    req.url_args = {}
                    break
                continue
            args = {}
            name = []
            for q, s in zip(p.split("/"), parts):
                if q[:1] == "<":
                    if not s:
                        break
                    args[q[1:-1]] = s
                elif q != s:
                    break
                elif q:
                    name.append(q)
            else:
                f = "_".join(name) or "index"
                req.url_args = args
                break
        # The optional API token (setting api_token; empty = none, as the API
        # reference has it). /health (monitors) and the page (no data: it
        # asks for the token; a browser at the board's address gets it) are open.
        token = self.app.settings.get("api_token")
        if token and path not in ("/health", "/ui") and not (
                path == "/" and "text/html" in req.headers.get("Accept", "")):
            # loaded on first use: only a board with a token checks it (~0.5 KiB of heap)
            from .token import allowed

            if not allowed(req, token):
                return 401, "", None
        if f == 404:
            return f, "", None
        if req.method != ("POST" if path in _UPLOADS else "GET"):  # microdot would route HEAD to GET handlers
            return 405, "", None
        req.g.handler = f
        return _run, "", None

    async def dispatch_request(self, req):
        # An upload's body may be larger than any other request's: the limit
        # rises for it alone (the body stays a stream, never read whole).
        if req and req.method == "POST" and req.path in _UPLOADS:
            req.max_content_length = _UPLOAD_MAX
        return await Microdot.dispatch_request(self, req)

    async def error_response(self, req, status, reason=None):
        # loaded on first use: a refused request is rare (http_errors ~0.8 KiB of heap)
        from .errors import error_response

        return await error_response(self, req, status, reason)


create_app = Server  # app.py, the tests and the bench build the API with this


async def serve(app):
    # Listens on the board's address; one line when it does.
    api = create_app(app)
    host, port = app.board.http_host, app.board.http_port
    task = asyncio.create_task(api.start_server(host=host, port=port))
    try:
        while api.server is None:
            if task.done():
                await task
                return
            await asyncio.sleep(0.01)
        shown = app.state.ip if host == "0.0.0.0" and app.state.ip else host
        app.log("HTTP on http://%s:%d/" % (shown, port))
        app.booted("radio")  # WiFi mode is up once HTTP listens
        app.serving()
        await task
    except OSError as e:
        app.log("http: cannot listen on %s:%d (%s)" % (host, port, e))
        raise
    finally:
        task.cancel()
        if api.server is not None:
            api.server.close()
            if _MICROPYTHON:  # its listening socket closes only when its task has run
                await api.server.wait_closed()
        if api.hub:
            api.hub.close_all()
