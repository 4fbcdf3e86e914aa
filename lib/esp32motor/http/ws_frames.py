# RFC 6455 for the /ws route, our own (microdot's reader takes a short read
# for the end of the connection and accepts unmasked, reserved and oversized
# frames). A server must fail the connection on a protocol error (RFC 6455
# 7.1.7), with the close codes of 7.4.1; Conn.receive raises Closed for that.
import asyncio

from ..compat import const
from ..errors import CommandError

# opcodes
CONT = const(0)
TEXT = const(1)
BINARY = const(2)
CLOSE = const(8)
PING = const(9)
PONG = const(10)
# close codes
NORMAL = const(1000)
GOING_AWAY = const(1001)
PROTOCOL = const(1002)
UNSUPPORTED = const(1003)
POLICY = const(1008)
TOO_BIG = const(1009)

MAX_MESSAGE = const(512)  # a command is a few dozen bytes
_CONTROL_MAX = const(125)
_GUID = b"258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
_CLOSE_WAIT_S = const(1)  # a client that does not read cannot hold a close


class Closed(Exception):
    # The connection ends: the client closed (its code echoed) or broke the
    # protocol (the code says how); reason is the close frame's text.
    def __init__(self, code, reason=""):
        super().__init__(code, reason)
        self.code = code
        self.reason = reason


def upgrade_key(headers):
    # The client's Sec-WebSocket-Key, or a 400 that says what is missing.
    if (headers.get("Upgrade", "").lower() != "websocket"
            or "upgrade" not in headers.get("Connection", "").lower()
            or not headers.get("Sec-WebSocket-Key")):
        raise CommandError("/ws needs a WebSocket upgrade (Upgrade: websocket, Connection: Upgrade, Sec-WebSocket-Key)")
    if headers.get("Sec-WebSocket-Version") != "13":
        raise CommandError("WebSocket version must be 13")
    return headers["Sec-WebSocket-Key"]


def accept(key):
    # Sec-WebSocket-Accept for a key (RFC 6455 4.2.2).
    import binascii
    import hashlib

    return binascii.b2a_base64(hashlib.sha1(key.encode() + _GUID).digest())[:-1]


def handshake(key):
    return (b"HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            b"Sec-WebSocket-Accept: " + accept(key) + b"\r\n\r\n")


def frame(op, payload):
    # One unfragmented server frame (servers never mask).
    n = len(payload)
    if n < 126:
        head = bytes((0x80 | op, n))
    elif n < 65536:
        head = bytes((0x80 | op, 126)) + n.to_bytes(2, "big")
    else:
        head = bytes((0x80 | op, 127)) + n.to_bytes(8, "big")
    return head + payload


def close_payload(code, reason=""):
    return b"" if code is None else code.to_bytes(2, "big") + reason.encode()[:_CONTROL_MAX - 2]


def check_header(b0, b1):
    # The first two bytes of a client frame -> (fin, opcode, length code);
    # raises Closed for what the RFC says fails the connection.
    if b0 & 0x70:
        raise Closed(PROTOCOL, "RSV bits set without an extension")
    op = b0 & 0x0F
    if op not in (CONT, TEXT, BINARY, CLOSE, PING, PONG):
        raise Closed(PROTOCOL, "Reserved opcode %d" % op)
    if not b1 & 0x80:
        raise Closed(PROTOCOL, "Client frames must be masked")
    n = b1 & 0x7F
    fin = b0 & 0x80
    if op >= CLOSE and (not fin or n > _CONTROL_MAX):
        raise Closed(PROTOCOL, "Control frames must be unfragmented and at most 125 bytes")
    if op == BINARY:
        raise Closed(UNSUPPORTED, "Text frames only (JSON commands)")
    return fin, op, n


def unmask(mask, data):
    out = bytearray(data)
    for i in range(len(out)):
        out[i] ^= mask[i & 3]
    return out


class Conn:
    # One upgraded connection: exact reads from `reader` (readexactly), frames
    # out on `writer` (awrite), one at a time.
    def __init__(self, reader, writer, max_message=MAX_MESSAGE):
        self.r = reader
        self.w = writer
        self.max = max_message
        self.lock = asyncio.Lock()
        self.frag = None  # the text so far of a fragmented message

    async def receive(self):
        # The next complete text message (bytes), or None after a control
        # frame (answered here); raises Closed, or EOFError/OSError when the
        # socket goes away.
        rd = self.r.readexactly
        b = await rd(2)
        fin, op, n = check_header(b[0], b[1])
        if n == 126:
            n = int.from_bytes(await rd(2), "big")
        elif n == 127:
            n = int.from_bytes(await rd(8), "big")
        if n > self.max or (self.frag is not None and op == CONT and len(self.frag) + n > self.max):
            raise Closed(TOO_BIG, "Message too big (at most %d bytes)" % self.max)
        mask = await rd(4)
        data = unmask(mask, await rd(n)) if n else b""
        if op == PING:
            await self.send(PONG, bytes(data))
            return None
        if op == PONG:
            return None
        if op == CLOSE:
            if len(data) == 1:
                raise Closed(PROTOCOL, "Close frame of one byte")
            code = int.from_bytes(data[:2], "big") if data else None
            if code is not None and not (3000 <= code <= 4999 or 1000 <= code <= 1014 and code not in (1004, 1005, 1006)):
                raise Closed(PROTOCOL, "Invalid close code")
            raise Closed(code)
        if op == CONT:
            if self.frag is None:
                raise Closed(PROTOCOL, "Continuation frame outside a message")
            self.frag += data
        elif self.frag is not None:
            raise Closed(PROTOCOL, "New message inside a fragmented one")
        else:
            self.frag = data
        if not fin:
            return None
        text, self.frag = bytes(self.frag), None
        return text

    async def send(self, op, payload):
        async with self.lock:  # replies and pushes never interleave on the wire
            await self.w.awrite(frame(op, payload))

    async def close(self, code, reason=""):
        # Our close frame, best effort (the socket may be gone already), then
        # what the client still sends until it closes, for a bounded time: a
        # socket closed with unread bytes is reset, and the reset can discard
        # our close frame before the client reads it (MicroPython reads only
        # on demand; CPython's transport has read them already).
        try:
            await asyncio.wait_for(self.send(CLOSE, close_payload(code, reason)), _CLOSE_WAIT_S)
            await asyncio.wait_for(self._drain(), _CLOSE_WAIT_S)
        except Exception:
            pass

    async def _drain(self):
        while await self.r.read(256):
            pass
