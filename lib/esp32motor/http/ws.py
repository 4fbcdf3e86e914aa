# WebSocket /ws (the face loads this with the first client): JSON commands
# in, through the same command layer as HTTP; the state snapshot out whenever
# it changes, at most 20 times a second. The framing is RFC 6455 and our own
# (ws_frames.py): exact reads however the frames are split, and a protocol
# error fails the connection with its code.
import asyncio
import json

from .. import release
from ..compat import const, in_order, ticks_diff
from ..errors import CommandError
from . import ws_frames as wf

PUSH_MS = const(50)                  # at most 20 state messages a second
MAX_CLIENTS = const(4)               # open WebSockets at once; the next gets 503
IDLE_MS = const(30000)               # no frame for this long: closed (pinged at half)
_WATCH_MS = const(1000)


class Hub:
    # Every open /ws socket; one task pings and closes the idle ones. A
    # client that holds motor control and leaves stops the motors. The server
    # keeps it while a /ws request is served (upgrade to the end of _serve).
    def __init__(self, app):
        self.app = app
        self.clients = []
        self.watcher = None
        self.sessions = 0  # /ws requests being served, the handshake's included
        app.state.subscribe(self.changed)

    def end(self):
        # No session left: the state no longer tells this hub of changes.
        self.app.state.unsubscribe(self.changed)

    def changed(self, topic):
        # A new (or removed) API token: no socket stays open under the old one.
        if topic == "api_token":
            for c in list(self.clients):
                c.kick(wf.POLICY, "API token changed")

    def join(self, c):
        self.clients.append(c)
        if self.watcher is None and c.conn is not None:
            self.watcher = asyncio.create_task(self._watch())

    def leave(self, c):
        if c in self.clients:
            self.clients.remove(c)
        self.app.commands.let_go(c, "websocket disconnect")

    def close_all(self):
        for c in list(self.clients):
            c.close()

    async def _watch(self):
        board = self.app.board
        # the simulator's --ws-idle-ms shortens it for tests (board.ws_idle_ms); None on a real board
        limit = board.ws_idle_ms or IDLE_MS
        try:
            while self.clients:
                await board.sleep_ms(min(_WATCH_MS, limit // 4))
                now = board.ticks_ms()
                for c in list(self.clients):
                    idle = ticks_diff(now, c.rx_ms)
                    if idle >= limit:
                        c.kick(wf.GOING_AWAY, "Idle for %d s" % (limit // 1000))
                    elif idle >= limit // 2 and not c.pinged:
                        c.pinged = True
                        try:
                            await c.conn.send(wf.PING, b"idle?")
                        except Exception:
                            c.kick(wf.GOING_AWAY, "")
        finally:
            self.watcher = None


class Client:
    # One connection: its commands, its pushes, its place in control.
    def __init__(self, hub, send, conn=None):
        self.hub = hub
        self.app = hub.app
        self.cmd = hub.app.commands
        self.send = send          # async send(obj)
        self.conn = conn          # ws_frames.Conn, None in unit tests
        self.dirty = asyncio.Event()
        self.closed = False
        self.task = None          # the task reading this socket (kick cancels it)
        self.kicked = None        # (code, reason) when closed from outside
        self.rx_ms = hub.app.board.ticks_ms()
        self.pinged = False
        self.last_heartbeat_ms = None
        hub.join(self)

    def changed(self, topic):
        self.dirty.set()

    def close(self):
        self.kick(wf.GOING_AWAY, "Server shutting down")

    def kick(self, code, reason):
        # Closed from outside (token change, idle, shutdown, the socket cap):
        # the reader stops and sends the close frame.
        if self.kicked is None:
            self.kicked = (code, reason)
            self.closed = True
            self.dirty.set()
            if self.task is not None:
                self.task.cancel()

    async def pusher(self):
        # Changes that arrive while waiting out PUSH_MS go out as one message.
        board = self.app.board
        try:
            while not self.closed:
                await self.dirty.wait()
                self.dirty.clear()
                if self.closed:
                    break
                await self.send({"type": "state", "state": self.cmd.snapshot()})
                await board.sleep_ms(PUSH_MS)
        except Exception:
            pass  # the socket went away; the receive side cleans up

    async def handle(self, text):
        # One message -> one reply; an invalid one changes nothing.
        try:
            msg = json.loads(text)
        except Exception:
            msg = None
        if not isinstance(msg, dict):
            return {"type": "error", "status": 400, "error": "Message must be a JSON object"}
        name = msg.get("cmd")
        out = {"cmd": name}
        if "id" in msg:
            out["id"] = msg["id"]
        cmd = self.cmd
        try:
            if name == "motors":  # only the given motors, as /motors
                r = in_order(cmd.set_named_motors(msg, self), self.app.state.motor_ids)  # a, b, c, d as /motors
            elif name == "servo":
                r = {"angle": cmd.set_servo(msg.get("angle"))}
            elif name == "heartbeat":
                r = cmd.heartbeat(msg.get("timeout_ms"), self)
                self.last_heartbeat_ms = self.app.board.ticks_ms()
            elif name == "state":
                r = cmd.snapshot()
            elif name == "st_telemetry":  # as /st/telemetry; the states come in the pushes
                r = cmd.st_telemetry(msg.get("hz"), msg.get("ids"), msg.get("ms"))
            else:
                raise CommandError("Unknown cmd (motors, servo, heartbeat, state, st_telemetry)")
            out["result"] = r
            out["type"] = "reply"
        except CommandError as e:
            out["type"] = "error"
            out["status"] = e.status
            out["error"] = e.message
        return out


async def run_client(hub, conn):
    # Serves one connection until it closes; every way it ends sends a close
    # frame when the socket is still there, and lets go of control.
    async def send(obj):
        await conn.send(wf.TEXT, json.dumps(obj).encode())

    c = Client(hub, send, conn)
    state = hub.app.state
    pusher = None
    code, reason, gone = wf.NORMAL, "", False
    try:  # from here every way out lets go of what the client registered
        conn.r.client = c  # the server's _Head: the socket cap sees it as a WebSocket
        c.task = asyncio.current_task()
        state.subscribe(c.changed)
        c.dirty.set()  # the state right away
        pusher = asyncio.create_task(c.pusher())
        while not c.closed:
            text = await conn.receive()
            c.rx_ms = hub.app.board.ticks_ms()
            c.pinged = False
            if text is None:  # a ping, a pong
                continue
            try:
                text = text.decode()
            except UnicodeError:
                await send({"type": "error", "status": 400, "error": "Message must be UTF-8 JSON"})
                continue
            await send(await c.handle(text))
    except wf.Closed as e:  # the client's close, or a protocol error
        code, reason = e.code, e.reason
    except asyncio.CancelledError:
        if c.kicked is None:
            raise  # the server stopping: microdot's task ends
        code, reason = c.kicked
    except Exception:  # the socket went away (reset, mid-frame EOF): nothing to tell
        gone = True
    finally:
        c.closed = True
        c.dirty.set()
        if pusher is not None:
            pusher.cancel()
        state.unsubscribe(c.changed)
        hub.leave(c)
    if not gone:
        await conn.close(code, reason)
    from microdot import Response

    return Response.already_handled


def upgrade(req):
    # The /ws route. The upgrade is checked (a plain GET gets 400) and the
    # cap applies (503).
    s = req.app  # the server: its hub is closed on shutdown
    hub = s.hub
    try:
        key = wf.upgrade_key(req.headers)
    except CommandError:
        if hub is None:  # no client: the parts go again
            _forget()
        raise
    if hub is None:
        hub = s.hub = Hub(s.app)
    elif len(hub.clients) >= MAX_CLIENTS:
        raise CommandError("Too many WebSocket clients (at most %d at once): close one first" % MAX_CLIENTS, 503)
    return _serve(s, hub, req, key)


async def _serve(s, hub, req, key):
    # One session; the last one to end drops the hub and the parts.
    hub.sessions += 1
    try:
        reader, writer = req.sock
        await writer.awrite(wf.handshake(key))
        return await run_client(hub, wf.Conn(reader, writer))
    finally:
        hub.sessions -= 1
        if not hub.sessions and s.hub is hub:
            s.hub = None
            hub.end()
            _forget()


def _forget():
    # No client left: this module and ws_frames.py are forgotten
    # (esp32motor.release; the hub held what a session keeps, and nothing
    # else keeps their classes); the next client loads them again.
    release(wf.__name__)
    release(__name__)
