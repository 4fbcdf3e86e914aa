# The servo-bus bridge modes (README "Use the board as a servo adapter"), loaded on
# first use. The board runs the forwarding in C when the firmware has the stbus
# module (board.c_bridge), else the Python twin (st3215/bridge.py) does.
#   usb(app, io, baud)  the console's byte stream (UART0) bridged to the bus; run by
#                       the console task after `bridge usb`, until the BOOT button,
#                       a held break or a reset
#   serve_tcp(app)      the `bridge_port` TCP server: one client at a time, the API
#                       token as the first line when one is set
import asyncio

from .compat import const
from .errors import CommandError

_POLL_MS = const(20)     # how often the end, the BOOT button and the break are checked
_TOKEN_S = const(5)      # a client has this long to send the token line
_TOKEN_MAX = const(80)
_HELD = const(10)        # log lines kept while the console is bridged, shown after
BUSY = b"bridge: busy, one client at a time\r\n"


class _ConsoleHost:
    # The console's io (getc/write, see console/session.py) as the bridge's host.
    def __init__(self, io, sleep_ms):
        self.io = io
        self.sleep = sleep_ms
        self.brk = getattr(io, "break_held", None)
        self.closed = False

    async def read(self):
        io = self.io
        while True:
            if self.closed:
                return b""
            if self.brk is not None and self.brk():
                return None
            out = bytearray()
            while len(out) < 256:
                c = io.getc()
                if c is None:
                    break
                if c < 0:
                    self.closed = True
                    break
                out.append(c)
            if out:
                return bytes(out)
            if not self.closed:
                await self.sleep(1)

    async def write(self, data):
        self.io.write(data)


class _StreamHost:
    # An asyncio stream pair (a TCP client) as the bridge's host.
    def __init__(self, reader, writer):
        self.r = reader
        self.w = writer

    async def read(self):
        return await self.r.read(256)

    async def write(self, data):
        self.w.write(data)
        await self.w.drain()


def _engine(app, kind, host, twin_host, baud):
    # The C bridge when the board has one for this bus, else the Python twin.
    board = app.board
    echo = app.cfg.st_echo
    e = board.c_bridge(app.st_bus, kind, host, baud, echo)
    if e is None:
        from .st3215.bridge import Bridge

        e = Bridge(app.st_bus.stream, twin_host, board.sleep_ms, echo)
    return e


async def _watch(app, engine, boot, token=None):
    # Until the engine ends; the BOOT button (USB mode) ends it too, and for a
    # TCP client a change of api_token from the one it came in under.
    board = app.board
    while True:
        why = engine.end()
        if why:
            return why
        if boot and board.boot_button(app.cfg):
            engine.stop()
            return "BOOT button"
        if token is not None and app.settings.get("api_token") != token:
            engine.stop()
            return TOKEN_CHANGED
        await board.sleep_ms(_POLL_MS)


class _Held:
    # Stands in for the log's output while UART0 carries servo bytes.
    def __init__(self):
        self.lines = []
        self.dropped = 0

    def __call__(self, *args, **kw):
        if len(self.lines) >= _HELD:
            self.lines.pop(0)
            self.dropped += 1
        self.lines.append(" ".join(str(a) for a in args))


async def usb(app, io, baud):
    # -> the line the console prints when it is back.
    log = app.log
    out, guard = log.out, log.guard
    held = log.out = _Held()
    log.guard = None
    setb = app.board.console_baud
    why = engine = None
    n = (0, 0)
    try:
        setb(baud)
        engine = _engine(app, "usb", io, _ConsoleHost(io, app.board.sleep_ms), baud)
        why = await _watch(app, engine, True)
        n = engine.counts()
    except (OSError, ValueError) as e:
        why = "could not start: %s" % e
    finally:
        if engine is not None:
            engine.stop()  # ended already, or the app is stopping
        setb(0)  # the console's own rate again
        log.out, log.guard = out, guard
        app.commands.bridge_end(why or "stopped")
    for line in held.lines:
        log(line)
    if held.dropped:
        log("bridge: %d earlier log lines dropped" % held.dropped)
    return "bridge: ended (%s) after %d bytes to the bus, %d back; console back" % (why, n[0], n[1])


TOKEN_CHANGED = "API token changed"


async def _token_line(reader):
    # The first line, read a byte at a time so no servo byte after it is taken.
    line = b""
    while len(line) <= _TOKEN_MAX:
        b = await reader.read(1)
        if not b:
            return None
        if b == b"\n":
            return line.rstrip(b"\r").decode()
        line += b
    return None


async def _drop_input(reader):
    # What a refused client already sent, read and dropped: a socket closed
    # with bytes unread sends a reset, and the client can lose the refusal
    # (MicroPython reads only what it is asked for). HTTP's refusals do the same.
    from .clients import drain

    await drain(reader)


async def _client(app, reader, writer, busy):
    c = app.commands
    if busy[0] or app.state.bridge:
        writer.write(BUSY)
        await writer.drain()
        await _drop_input(reader)
        return
    busy[0] = True
    try:
        token = app.settings.get("api_token")
        if token:
            from .clients import same

            try:
                line = await asyncio.wait_for(_token_line(reader), _TOKEN_S)
            except (asyncio.TimeoutError, UnicodeError, OSError):
                line = None
            if line is None or not same(token, line):
                writer.write(b"bridge: wrong or missing token (send it as the first line)\r\n")
                await writer.drain()
                app.log("bridge: TCP client refused (token)")
                await _drop_input(reader)
                return
        try:
            await c.bridge_begin("tcp")
        except CommandError as e:
            writer.write(("bridge: %s\r\n" % e.message).encode())
            await writer.drain()
            return
        why = "stopped"
        engine = None
        try:
            engine = _engine(app, "tcp", writer, _StreamHost(reader, writer), 0)
            why = await _watch(app, engine, False, token or "")
            if why == TOKEN_CHANGED:
                writer.write(b"\r\nbridge: API token changed (connect again with the new one)\r\n")
                await writer.drain()
        except (OSError, ValueError) as e:
            why = "could not start: %s" % e
        finally:
            if engine is not None:
                engine.stop()
            c.bridge_end(why)
    finally:
        busy[0] = False


async def serve_tcp(app):
    # The app's TCP bridge task (bridge_port set, WiFi up).
    board, log = app.board, app.log
    port = app.settings.get("bridge_port")
    if port == board.http_port:
        log("bridge: bridge_port %d is the HTTP port; TCP bridge off" % port)
        return
    busy = [False]

    async def client(reader, writer):
        try:  # a reply is small and wanted now: no Nagle delay
            import socket

            s = getattr(writer, "s", None) or writer.get_extra_info("socket")  # MicroPython, CPython
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except Exception:  # a port without the option
            pass
        try:
            await _client(app, reader, writer, busy)
        except Exception as e:  # one client's failure must not end the server
            log("bridge: client failed (%r)" % e)
        finally:
            try:
                writer.close()
                await writer.wait_closed()
            except Exception:
                pass

    server = await asyncio.start_server(client, board.http_host, port)
    log("bridge: TCP bridge on port %d%s" % (port, ", token required" if app.settings.get("api_token") else ""))
    try:
        while True:
            await board.sleep_ms(60000)
    finally:
        server.close()
