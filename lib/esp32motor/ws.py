# WebSocket /ws (loaded by the first client): JSON commands in, through the same command layer as HTTP;
# the state snapshot out whenever it changes, at most 20 times a second.
import asyncio
import json

from .compat import const
from .errors import CommandError

PUSH_MS = const(50)                  # at most 20 state messages a second


class Hub:
    # Every open /ws socket. `drivers` are the clients that set a motor: when
    # the last one leaves, on_last_driver_gone(client) runs (the seam for
    # stopping the motors on loss of control).
    def __init__(self, app):
        self.app = app
        self.clients = []
        self.drivers = []

    def on_last_driver_gone(self, c):
        self.app.commands.stop_motors("websocket disconnect")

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


class Client:
    def __init__(self, hub, send, closer=None):
        self.hub = hub
        self.app = hub.app
        self.cmd = hub.app.commands
        self.send = send          # async send(obj)
        self.closer = closer      # closes the connection (shutdown)
        self.dirty = asyncio.Event()
        self.closed = False
        self.last_heartbeat_ms = None
        hub.clients.append(self)  # joins its hub

    def changed(self, topic):
        self.dirty.set()

    def close(self):
        self.closed = True
        self.dirty.set()
        if self.closer:
            try:
                self.closer()
            except Exception:
                pass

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
                ids = self.app.state.motor_ids
                values = {}
                for m in ids:
                    if m in msg:
                        values[m] = msg[m]
                new = cmd.set_motors(values)
                d = self.hub.drivers
                if self not in d:
                    d.append(self)
                r = {}
                for i, m in enumerate(ids):
                    r[m] = new[i] if m in values else None
            elif name == "servo":
                r = {"angle": cmd.set_servo(msg.get("angle"))}
            elif name == "heartbeat":
                self.last_heartbeat_ms = self.app.board.ticks_ms()
                r = getattr(cmd, "heartbeat", None)
                r = r(msg.get("timeout_ms")) if r else {"ok": True}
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


async def run_client(hub, ws):
    # Serves one connection until it closes.
    lock = asyncio.Lock()

    async def send(obj):
        async with lock:  # replies and pushes never interleave on the wire
            await ws.send(json.dumps(obj))

    c = Client(hub, send, getattr(ws.request.sock[1], "close", None))
    state = hub.app.state
    state.subscribe(c.changed)
    c.dirty.set()  # the state right away
    pusher = asyncio.create_task(c.pusher())
    try:
        while not c.closed:
            try:
                text = await ws.receive()
            except UnicodeError:
                await send({"type": "error", "status": 400, "error": "Message must be UTF-8 JSON"})
                continue
            await send(await c.handle(text))
    finally:
        c.closed = True
        c.dirty.set()
        pusher.cancel()
        state.unsubscribe(c.changed)
        hub.leave(c)


def ws(req):
    # The /ws route: http_api loads this module with the first client.
    s = req.app  # the http_api Server: its hub is closed on shutdown
    if s.ws is None:
        from microdot.websocket import WebSocket, with_websocket

        WebSocket.max_message_length = 512  # a command is a few dozen bytes
        hub = s.hub = Hub(s.app)
        s.ws = with_websocket(lambda req, ws: run_client(hub, ws))
    return s.ws(req)
