# The REST API's server (the http face loads it at boot, with serve): microdot
# with the board's limits. Every request head is read in bounded chunks and
# checked before microdot parses it, idle connections are closed, at most
# _MAX_SOCKETS are open; the routes are the face's table (find_route).
import asyncio
import sys

from microdot import Microdot, Request

from .. import release
from ..compat import const, ticks_diff, ticks_ms
from . import route, run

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
UPLOADS = ("/ota/bundle", "/ota/firmware")
_UPLOAD_MAX = const(0x200000)
_EDROP = const(104)  # a socket errno microdot mutes: it answers 400, no traceback
# Why a head is refused: a key of errors.py's REFUSED, whose texts load with
# the first refusal.
_MALFORMED = const(1)
_TOO_LARGE = const(2)
_INCOMPLETE = const(3)
_VERSION = const(4)
_CHUNKED = const(5)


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
    refused = None  # why its head was refused (a REFUSED key): microdot's 400 says so (errors.py)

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
            except OSError as e:
                if len(e.args) > 1 and e.args[0] == _EDROP:
                    self.refused = e.args[1]
                from ..clients import drain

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
                    _refuse(_TOO_LARGE)
                if end >= 0:
                    need = end + _check(data[:end])
            if len(data) >= need >= 0:
                break
            chunk = await self.s.read(512)
            if not chunk:
                if data:  # refused: microdot answers 400, with the reason (refused)
                    _refuse(_INCOMPLETE)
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
    # microdot answers a request it cannot read with 400 and mutes this
    # errno; _Head.readline keeps why for that answer.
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
            _refuse(_VERSION)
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
                    _refuse(_CHUNKED)
        url = url.decode()
        if "?" in url and "%" in url:  # microdot's decoding fails only on a %-escape
            Request._parse_urlencoded(None, url.split("?", 1)[-1])
    except OSError:
        raise
    except Exception:
        _refuse(_MALFORMED)
    return body if body <= Request.max_body_length else 0


class Server(Microdot):
    # microdot picks sync or async calling with inspect, which MicroPython's
    # inspect gets wrong for closures; so microdot only ever calls one module
    # level coroutine here, the face's run, and run calls the routes. Routes
    # are the pattern texts of the face's ROUTES: microdot's table would hold
    # a compiled regex and segment dicts per route.
    hub = None  # the ws.Hub while a /ws request is served: every open /ws socket

    def __init__(self, app):
        Microdot.__init__(self)
        self.app = app
        self.cmd = app.commands
        self.ids = list(app.state.motor_ids)
        self.options_handler = None  # OPTIONS is a method other than GET: 405
        self.conns = {}  # every open client connection (its _Head) -> its writer
        self._sweeper = None

    async def handle_request(self, reader, writer):
        head = _Head(reader)
        conns = self.conns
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
        for head in self.conns:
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
        del self.conns[head]
        head.task.cancel()

    async def _sweep(self):
        # An idle connection (a browser's spare preconnect, a stalled client,
        # a body that never comes) would hold one of the board's few sockets
        # forever: one task closes every connection whose head and body are
        # not in after _HEAD_TIMEOUT_S (a task per request would cost each
        # request its creation and cancel).
        conns = self.conns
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
        # The face's route for the path; the token is checked before any
        # route, so a refused request changes nothing.
        path = req.path
        found = route(path)
        # The optional API token (setting api_token; empty = none, as the API
        # reference has it). /health (monitors) and the page (no data: it
        # asks for the token; a browser at the board's address gets it) are open.
        token = self.app.settings.get("api_token")
        if token and path not in ("/health", "/ui") and not (
                path == "/" and "text/html" in req.headers.get("Accept", "")):
            # loaded on first use: only a board with a token checks it
            from .token import allowed

            if not allowed(req, token):
                return 401, "", None
        if found is None:
            return 404, "", None
        if req.method != ("POST" if path in UPLOADS else "GET"):  # microdot would route HEAD to GET handlers
            return 405, "", None
        req.g.handler, req.url_args = found
        return run, "", None

    async def dispatch_request(self, req):
        # An upload's body may be larger than any other request's: the limit
        # rises for it alone (the body stays a stream, never read whole).
        if req and req.method == "POST" and req.path in UPLOADS:
            req.max_content_length = _UPLOAD_MAX
        return await Microdot.dispatch_request(self, req)

    async def error_response(self, req, status, reason=None):
        # errors.py, for a refusal (they are rare): forgotten after
        from . import errors

        try:
            return await errors.error_response(self, req, status, reason)
        finally:
            release(errors.__name__)


async def serve(app):
    # Listens on the board's address; one line when it does.
    api = Server(app)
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
