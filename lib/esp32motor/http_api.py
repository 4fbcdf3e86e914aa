# REST API on microdot: URLs become command calls, results become the API
# reference's JSON. Validation is the command layer's; this file translates.
import asyncio
import json

from microdot import Microdot, Request, Response

from . import auth
from .compat import const
from .errors import CommandError

# Limits, set deliberately: every endpoint is a short GET, so a request
# head is small and a body is never needed.
_HEAD_MAX = const(2048)            # request line + headers, bytes
_HEAD_TIMEOUT_S = const(10)       # a client that never finishes its head
Request.max_readline = _HEAD_MAX
Request.max_content_length = 256  # larger bodies: 413
Request.max_body_length = 256
_EDROP = const(104)  # a socket errno microdot mutes: it answers 400, no traceback

_ST_ADDED = (
    "/st",
    "/st/scan?from=<1-253>&to=<1-253>",
    "/st/<id>",
    "/st/<id>/pos/<0-4095>?speed=<0-4095>&acc=<0-254>",
    "/st/all?<id>=<pos>&...&speed=<0-4095>&acc=<0-254>",
    "/st/<id>/torque/<0|1>",
    "/st/torque/<0|1>",
    "/st/<id>/setid/<new>",
    "/st/<id>/ping",
)
_ADDED = ("/motors?<id>=<power>&...", "/state", "/ws", "/ui", "/settings", "/settings?<name>=<value>",
          "/heartbeat?timeout_ms=<0-600000>") + _ST_ADDED
_JSON = "application/json"
_HTML = "text/html; charset=UTF-8"
PAGE = __file__.rsplit("/", 1)[0] + "/ui.html"


def endpoints(ids):
    # The reference's list for the motors this build has, then the additions.
    e = ["/servo/<angle>", "/servo?angle=<0-180>"]
    for m in ids:
        e.append("/motor/%s/<power>" % m)
    e.append("/motor/<%s>?power=<-100 to 100>" % "|".join(ids))
    e.extend(_ADDED)
    return e


_REASONS = {400: "Bad Request", 401: "Unauthorized", 404: "Not Found", 405: "Method Not Allowed", 409: "Conflict",
            413: "Payload Too Large", 500: "Internal Server Error", 502: "Bad Gateway",
            504: "Gateway Timeout"}


def reply(obj, status=200, headers=None):
    h = {"Content-Type": _JSON}
    if headers:
        h.update(headers)
    return Response(json.dumps(obj), status, h, _REASONS.get(status))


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
    # Every route runs through here (see Server.find_route): sync or async
    # handlers, a CommandError becomes its status and JSON.
    try:
        r = req.g.handler(req, **kw)
        if hasattr(r, "send"):
            r = await r
    except CommandError as e:
        return reply({"error": e.message}, e.status)
    return reply(r) if isinstance(r, (dict, list)) else r


def _ids(r):
    return r if isinstance(r, dict) else {"ids": list(r)}


class _AfterSend:
    # A response body that runs `then` once the body has been written, so the
    # reboot after /radio/ble never cuts the answer off.
    def __init__(self, body, then):
        self.body = body
        self.then = then

    def __aiter__(self):
        return self

    async def __anext__(self):
        if self.body is None:
            then, self.then = self.then, None
            if then:
                then()
            raise StopAsyncIteration
        b, self.body = self.body, None
        return b


class _Head:
    # Wraps the client stream: reads the request head in bounded chunks
    # (_expire times it out) and checks it parses before microdot sees it,
    # so no client can make the board buffer unbounded lines or log a
    # traceback. After the head, reads pass through (WebSocket frames).
    def __init__(self, stream):
        self.s = stream
        self.lines = None
        self.rest = b""

    def _bad(self, why):
        Server.bad_request = why
        raise OSError(_EDROP, why)

    async def _load(self):
        data = b""
        while True:
            end = _head_end(data)
            if end >= 0:
                break
            if len(data) > _HEAD_MAX:
                self._bad("Request head too large (max %d bytes)" % _HEAD_MAX)
            chunk = await self.s.read(512)
            if not chunk:
                if data:
                    self._bad("Incomplete request")
                self.lines = []
                return
            data += chunk
        if end > _HEAD_MAX:
            self._bad("Request head too large (max %d bytes)" % _HEAD_MAX)
        self.rest = data[end:]
        self.lines = [ln + b"\n" for ln in data[:end].split(b"\n")[:-1]]
        try:
            _check_head(self.lines)
        except Exception:
            self._bad("Malformed request")

    async def readline(self):
        if self.lines is None:
            await self._load()
        if self.lines:
            return self.lines.pop(0)
        line = b""  # past the head (microdot reads none there)
        while len(line) <= _HEAD_MAX:
            c = await self.read(1)
            line += c
            if not c or c == b"\n":
                break
        return line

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


async def _expire(head, writer):
    # An idle connection (a browser's spare preconnect, a stalled client)
    # would hold one of the board's few sockets forever.
    await asyncio.sleep(_HEAD_TIMEOUT_S)
    if head.lines is None:
        writer.close()


def _head_end(data):
    # Index just past the blank line ending the head, or -1.
    ends = []
    for sep in (b"\r\n\r\n", b"\n\n"):
        i = data.find(sep)
        if i >= 0:
            ends.append(i + len(sep))
    return min(ends) if ends else -1


def _check_head(lines):
    # The steps microdot's Request takes, so none of them can raise there.
    method, url, version = lines[0].strip().decode().split()
    version.split("/", 1)[1]
    for ln in lines[1:]:
        ln = ln.strip()
        if not ln:
            continue
        name, value = ln.decode().split(":", 1)
        if name.strip().lower() == "content-length" and int(value.strip()) < 0:
            raise ValueError("negative length")
    if "?" in url:
        Request._parse_urlencoded(None, url.split("?", 1)[1])


class Server(Microdot):
    # microdot picks sync or async calling with inspect, which MicroPython's
    # inspect gets wrong for closures; so microdot only ever calls module
    # level coroutines here, and _run calls the routes.
    bad_request = None  # why the last unparseable request was refused

    def __init__(self, app):
        Microdot.__init__(self)
        self.app = app
        self.cmd = app.commands
        self.options_handler = None  # OPTIONS is a method other than GET: 405
        self.routes = []  # (slashes, pattern, handler), in order; see _match
        for code, fn in ((400, _e400), (404, _e404), (405, _e405), (413, _e413), (500, _e500)):
            self.errorhandler(code)(fn)

    async def handle_request(self, reader, writer):
        head = _Head(reader)
        timer = asyncio.create_task(_expire(head, writer))
        try:
            await Microdot.handle_request(self, head, writer)
        finally:
            timer.cancel()

    def get(self, pattern):
        # Routes are kept as their pattern text: microdot's table would hold a
        # compiled regex and segment dicts per route (~9 KiB for this API).
        def add(f):
            self.routes.append((pattern.count("/"), pattern, f))
            return f

        return add

    def find_route(self, req):
        f, prefix, sub = 404, "", None
        parts = req.path.split("/")
        n = len(parts) - 1
        req.url_args = None
        for c, pattern, h in self.routes:
            args = _match(pattern, parts) if c == n else None
            if args is not None:
                f, req.url_args = h, args
                break
        if not self._authorized(req):  # before any route, so nothing changes
            req.g.handler = _denied
            req.url_args = {}
            return _run, prefix, sub
        if callable(f):
            if req.method != "GET":  # microdot would route HEAD to GET handlers
                return 405, prefix, sub
            req.g.handler = f
            f = _run
        return f, prefix, sub

    def _authorized(self, req):
        query = req.args.getlist("token") if "token" in req.args else None
        path = req.path
        if path == "/" and "text/html" in req.headers.get("Accept", ""):
            path = "/ui"  # a browser at the board's address gets the page
        return auth.allowed(self.app.settings.get("api_token"), path,
                            req.headers.get("Authorization"), query)


def _match(pattern, parts):
    # {name: segment} when the path's parts fit the pattern, else None: what
    # microdot's regex for it does (a <name> is one non-empty segment).
    ps = pattern.split("/")
    if len(ps) != len(parts):
        return None
    args = {}
    for p, s in zip(ps, parts):
        if p[:1] == "<":
            if not s:
                return None
            args[p[1:-1]] = s
        elif p != s:
            return None
    return args


def _denied(req):
    return reply({"error": auth.UNAUTHORIZED}, 401, {"WWW-Authenticate": "Bearer"})


async def _e400(req):
    why = Server.bad_request if req is None else None
    Server.bad_request = None
    return reply({"error": why or "Bad request"}, 400)


async def _e404(req):
    return reply({"error": "Not found (GET / lists the endpoints)"}, 404)


async def _e405(req):
    return reply({"error": "Method not allowed (the API takes GET only)"}, 405, {"Allow": "GET"})


async def _e413(req):
    return reply({"error": "Request too large (the API takes no body)"}, 413)


async def _e500(req):
    return reply({"error": "Internal error"}, 500)


def create_app(app):
    cmd = app.commands
    ids = list(app.state.motor_ids)
    api = Server(app)
    route = api.get

    @route("/")
    def index(req):
        if "text/html" in req.headers.get("Accept", ""):
            return page()
        return {"status": "ok", "message": "ESP32 Motor & Servo Controller", "endpoints": endpoints(ids)}

    @route("/ui")
    def ui(req):
        return page()

    @route("/health")
    def health(req):
        return {"healthy": True}

    @route("/config")
    def config(req):
        return cmd.config()

    @route("/state")
    def state(req):
        return cmd.snapshot()

    @route("/battery")
    def battery(req):
        return cmd.battery()

    @route("/radio/ble")
    def radio_ble(req):
        mode = cmd.set_radio_mode("ble", reboot=False)
        body = json.dumps({"ok": True, "mode": mode, "rebooting": True}).encode()
        r = Response(_AfterSend(body, lambda: cmd.reboot("radio mode ble")), 200, {"Content-Type": _JSON})
        r.headers["Content-Length"] = str(len(body))
        return r

    @route("/servo")
    def servo_q(req):
        return {"angle": cmd.set_servo(arg(req, "angle"))}

    @route("/servo/<angle>")
    def servo(req, angle):
        return {"angle": cmd.set_servo(angle)}

    @route("/motors")
    def motors(req):
        # Only the given motors change, all at once; the others are null.
        values = {}
        for m in ids:
            v = arg(req, m)
            if v is not None:
                values[m] = v
        new = cmd.set_motors(values)
        out = {}
        for i, m in enumerate(ids):
            out[m] = new[i] if m in values else None
        return out

    @route("/motor/<mid>")
    def motor_q(req, mid):
        return {"motor": mid, "power": cmd.set_motor(mid, arg(req, "power"))}

    @route("/motor/<mid>/<power>")
    def motor(req, mid, power):
        return {"motor": mid, "power": cmd.set_motor(mid, power)}

    @route("/settings")
    def settings(req):
        # No query: every setting (secrets masked); otherwise set them all
        # or none. `token` is the API token, never a setting.
        texts = {}
        for k in req.args:
            if k != "token":
                texts[k] = arg(req, k)
        return cmd.set_settings(texts) if texts else cmd.get_settings()

    @route("/heartbeat")
    def heartbeat(req):
        return cmd.heartbeat(arg(req, "timeout_ms"))

    _st_routes(route, cmd)
    hub = app.ws_hub = Hub(app)
    hub.on_last_driver_gone = lambda c: cmd.stop_motors("websocket disconnect")
    served = []  # ws.py and microdot.websocket (~15 KiB) load with the first client

    @route("/ws")
    async def ws_route(req):
        if not served:
            from . import ws

            served.append(ws.route(hub))
        return await served[0](req)

    return api


class Hub:
    # Every open /ws socket (ws.py serves them). `drivers` are the clients
    # that set a motor: when the last one leaves, on_last_driver_gone(client)
    # runs (the seam for stopping the motors on loss of control).
    def __init__(self, app):
        self.app = app
        self.clients = []
        self.drivers = []
        self.on_last_driver_gone = None

    def join(self, c):
        self.clients.append(c)

    def drove(self, c):
        if c not in self.drivers:
            self.drivers.append(c)

    def leave(self, c):
        if c in self.clients:
            self.clients.remove(c)
        if c in self.drivers:
            self.drivers.remove(c)
            if not self.drivers and self.on_last_driver_gone:
                self.on_last_driver_gone(c)
        if not self.clients:
            self.app.commands.lease_ms = 0  # a page's timeout request ends with it

    def close_all(self):
        for c in list(self.clients):
            c.close()


def _st_routes(route, cmd):
    # ST3215 bus servos, mirroring the console's `st` verbs. Literal routes
    # first: microdot takes the first pattern that matches.
    @route("/st")
    async def st_ids(req):
        r = cmd.st_ids()
        if hasattr(r, "send"):
            r = await r
        return _ids(r)

    @route("/st/scan")
    async def st_scan(req):
        return _ids(await cmd.st_scan(arg(req, "from"), arg(req, "to")))

    @route("/st/all")
    async def st_all(req):
        targets = {}
        for k in req.args:
            if k not in ("speed", "acc", "token"):
                targets[k] = arg(req, k)
        return await cmd.st_move_all(targets, speed=arg(req, "speed"), acc=arg(req, "acc"))

    @route("/st/torque/<on>")
    async def st_torque_all(req, on):
        return await cmd.st_torque(None, on)

    @route("/st/<sid>")
    async def st_state(req, sid):
        return await cmd.st_state(sid)

    @route("/st/<sid>/pos/<pos>")
    async def st_move(req, sid, pos):
        return await cmd.st_move(sid, pos, speed=arg(req, "speed"), acc=arg(req, "acc"))

    @route("/st/<sid>/torque/<on>")
    async def st_torque(req, sid, on):
        return await cmd.st_torque(sid, on)

    @route("/st/<sid>/setid/<new>")
    async def st_setid(req, sid, new):
        return _ids(await cmd.st_setid(sid, new))

    @route("/st/<sid>/ping")
    async def st_ping(req, sid):
        return await cmd.st_ping(sid)


def page():
    # A frozen image holds the page as a bytes constant in flash (module
    # esp32motor_ui, generated at build time); a filesystem install streams
    # ui.html next to this module in small chunks. Neither costs much heap.
    try:
        from esp32motor_ui import PAGE as body

        return Response(body, 200, {"Content-Type": _HTML})
    except ImportError:
        pass
    import os

    try:
        os.stat(PAGE)
    except OSError:
        return reply({"error": "Controller page not installed (ui.html missing)"}, 404)
    return Response.send_file(PAGE, content_type=_HTML)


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
        await task
    except OSError as e:
        app.log("http: cannot listen on %s:%d (%s)" % (host, port, e))
        raise
    finally:
        task.cancel()
        if api.server is not None:
            api.server.close()
        app.ws_hub.close_all()
