# REST API on microdot: URLs become command calls, results become the API
# reference's JSON. Validation is the command layer's; this file translates.
# Only what every request needs lives here; the rarely used routes are in
# http_st (/st...) and http_admin (/, /ui, /config, /settings, /radio/ble),
# the answers to refused requests in http_errors.
import asyncio
import json

from microdot import Microdot, Request, Response

from .compat import const, ticks_diff, ticks_ms
from .errors import CommandError

# Limits, set deliberately: every endpoint is a short GET, so a request
# head is small and a body is never needed.
_HEAD_MAX = const(2048)            # request line + headers, bytes
_HEAD_TIMEOUT_S = const(10)       # a client that never finishes its head
Request.max_readline = _HEAD_MAX
Request.max_content_length = 256  # larger bodies: 413
Request.max_body_length = 256
_EDROP = const(104)  # a socket errno microdot mutes: it answers 400, no traceback
_JSON = "application/json"
# A "|code text|" table: one string costs far less heap than a dict of strings.
_REASONS = ("|400 Bad Request|401 Unauthorized|404 Not Found|405 Method Not Allowed|409 Conflict"
            "|413 Payload Too Large|500 Internal Server Error|502 Bad Gateway|504 Gateway Timeout|")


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
            r = c.battery()
        elif f == "servo":
            r = {"angle": c.set_servo(kw.get("angle") or arg(req, "angle"))}
        elif f == "motors":  # only the given motors change, all at once; the others are null
            values = {}
            for m in s.ids:
                if m in req.args:
                    values[m] = arg(req, m)
            new = c.set_motors(values)
            r = {}
            for i, m in enumerate(s.ids):
                r[m] = new[i] if m in values else None
        elif f == "motor":
            m = kw["mid"]
            r = {"motor": m, "power": c.set_motor(m, kw.get("power") or arg(req, "power"))}
        elif f == "heartbeat":
            r = c.heartbeat(arg(req, "timeout_ms"))
        else:
            # loaded on first use: the WebSocket (ws.py and microdot.websocket
            # ~8 KiB of heap) and the rarely used routes (http_st ~1 KiB,
            # http_admin ~2.5 KiB)
            if f == "ws":
                from . import ws as m
            elif f == "st" or f[:3] == "st_":
                from . import http_st as m
            else:
                from . import http_admin as m
            r = getattr(m, f)(req, **kw)
            if hasattr(r, "send"):
                r = await r
    except CommandError as e:
        return reply({"error": e.message}, e.status)
    return reply(r) if isinstance(r, (dict, list)) else r


class _Head:
    # Wraps the client stream: reads the request head in bounded chunks
    # (Server._sweep times it out) and checks it parses before microdot sees it,
    # so no client can make the board buffer unbounded lines or log a
    # traceback. After the head, reads pass through (WebSocket frames).
    def __init__(self, stream):
        self.s = stream
        self.lines = None
        self.rest = b""
        self.t0 = ticks_ms()

    async def readline(self):
        # The first call reads and checks the whole head; past the head
        # microdot reads no line; none at all: an empty connection.
        if self.lines is None:
            data = b""
            while True:
                # the end of the head: just past its first blank line, or -1
                a, b = data.find(b"\r\n\r\n"), data.find(b"\n\n")
                a, b = a + 4 if a >= 0 else -1, b + 2 if b >= 0 else -1
                end = min(a, b) if a >= 0 and b >= 0 else max(a, b)
                if end >= 0 or len(data) > _HEAD_MAX:
                    break
                chunk = await self.s.read(512)
                if not chunk:
                    if data:  # refused: microdot answers 400 with Server.bad_request
                        Server.bad_request = why = "Incomplete request"
                        raise OSError(_EDROP, why)
                    self.lines = []
                    return b""
                data += chunk
            if end < 0 or end > _HEAD_MAX:
                Server.bad_request = why = "Request head too large (max %d bytes)" % _HEAD_MAX
                raise OSError(_EDROP, why)
            head, self.rest = data[:end], data[end:]
            lines = self.lines = [ln + b"\n" for ln in head.split(b"\n")[:-1]]
            # The steps of microdot's Request that can raise, so none can
            # there; each as cheap as it can be (this runs on every request).
            try:
                head.decode()  # microdot decodes every line ("\n" ends no UTF-8 sequence)
                method, url, version = lines[0].strip().decode().split()
                version.split("/", 1)[1]
                for ln in lines[1:]:
                    i = ln.find(b":")
                    if i < 0:
                        if ln.strip():
                            raise ValueError
                    elif i >= 14 and ln[:i].decode().strip().lower() == "content-length" and int(ln[i + 1:]) < 0:
                        raise ValueError
                if "?" in url and "%" in url:  # microdot's decoding fails only on a %-escape
                    Request._parse_urlencoded(None, url.split("?", 1)[-1])
            except Exception:
                Server.bad_request = why = "Malformed request"
                raise OSError(_EDROP, why)
        return self.lines.pop(0) if self.lines else b""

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


# The patterns, one text per number of segments (a path can only fit those
# with its own, so a request splits just one), each in microdot's order (the
# first that matches wins, so the literal /st routes come before /st/<sid>).
# A route's handler is named by its literal segments joined with "_" ("/" is
# index, /st/<sid>/pos/<pos> st_pos): _run answers the core routes itself;
# st* are in http_st, the others in http_admin.
_ROUTES = (
    "/ /ui /health /config /state /battery /servo /motors /settings /heartbeat /st /ws",
    "/radio/ble /servo/<angle> /motor/<mid> /st/scan /st/all /st/telemetry /st/<sid>",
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
    ws = None  # the /ws handler, once a client asked for it
    hub = None  # its ws.Hub: every open /ws socket

    def __init__(self, app):
        Microdot.__init__(self)
        self.app = app
        self.cmd = app.commands
        self.ids = list(app.state.motor_ids)
        self.options_handler = None  # OPTIONS is a method other than GET: 405
        self._heads = {}  # connection still in its head -> its writer (_sweep)
        self._sweeper = None

    async def handle_request(self, reader, writer):
        head = _Head(reader)
        heads = self._heads
        heads[head] = writer
        if self._sweeper is None:
            self._sweeper = asyncio.create_task(self._sweep())
        try:
            await Microdot.handle_request(self, head, writer)
        finally:
            heads.pop(head, None)

    async def _sweep(self):
        # An idle connection (a browser's spare preconnect, a stalled client)
        # would hold one of the board's few sockets forever: one task closes
        # every connection still in its head after _HEAD_TIMEOUT_S (a task
        # per request would cost each request its creation and cancel).
        heads = self._heads
        limit = int(_HEAD_TIMEOUT_S * 1000)
        try:
            while heads:
                await asyncio.sleep(min(1000, limit) / 1000)
                now = ticks_ms()
                for head in list(heads):
                    if head.lines is not None:  # past its head: a request running, a WebSocket
                        del heads[head]
                    elif ticks_diff(now, head.t0) >= limit:
                        try:
                            heads.pop(head).close()
                        except OSError:  # a socket the client already reset
                            pass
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
            from .http_token import allowed

            if not allowed(req, token):
                return 401, "", None
        if f == 404:
            return f, "", None
        if req.method != "GET":  # microdot would route HEAD to GET handlers
            return 405, "", None
        req.g.handler = f
        return _run, "", None

    async def error_response(self, req, status, reason=None):
        # loaded on first use: a refused request is rare (http_errors ~0.8 KiB of heap)
        from .http_errors import error_response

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
        await task
    except OSError as e:
        app.log("http: cannot listen on %s:%d (%s)" % (host, port, e))
        raise
    finally:
        task.cancel()
        if api.server is not None:
            api.server.close()
        if api.hub:
            api.hub.close_all()
