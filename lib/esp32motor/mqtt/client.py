# A minimal MQTT 3.1.1 client on asyncio streams, only what session.py uses:
# CONNECT with a last will and an optional user and password, QoS 0 PUBLISH
# both ways, one SUBSCRIBE, PINGREQ and DISCONNECT. Every read and write
# awaits the stream, so a broker that hangs, refuses or floods holds up only
# the task that waits on it. (Why not a library: README "MQTT".)
import asyncio

from ..compat import const

_MAX_IN = const(1024)  # a larger incoming packet is read past and dropped
_CHUNK = const(256)
_REFUSED = ("", "unacceptable protocol version", "client id rejected", "broker unavailable",
            "bad user name or password", "not authorized")


class MQTTError(Exception):
    pass


def _add(buf, s):
    # A UTF-8 string field: 2-byte length, then the bytes.
    if isinstance(s, str):
        s = s.encode()
    buf.append(len(s) >> 8)
    buf.append(len(s) & 0xFF)
    buf.extend(s)


def _packet(first, body):
    # Fixed header (type and flags, remaining length as 7-bit groups) + body.
    out = bytearray((first,))
    n = len(body)
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | 0x80 if n else b)
        if not n:
            break
    out.extend(body)
    return out


async def _within(aw, ms):
    # wait_for in ms on both runtimes; a timeout raises MQTTError
    try:
        return await asyncio.wait_for(aw, ms / 1000)
    except asyncio.TimeoutError:
        raise MQTTError("no answer within %d ms" % ms)


class Client:
    def __init__(self, timeout_ms):
        self.timeout_ms = timeout_ms  # connect, CONNACK and every write
        self._r = self._w = None
        self._lock = asyncio.Lock()  # two drains at once would send bytes twice on MicroPython

    async def connect(self, host, port, client_id, user, password, will_topic, will, keepalive_s):
        t = self.timeout_ms
        self._r, self._w = await _within(asyncio.open_connection(host, port), t)
        flags = 0x26  # clean session, a will at QoS 0, retained
        if user:
            flags |= 0x80
            if password:  # 3.1.1: a password only with a user name
                flags |= 0x40
        body = bytearray(b"\x00\x04MQTT\x04")
        body.append(flags)
        body.append(keepalive_s >> 8)
        body.append(keepalive_s & 0xFF)
        for field in (client_id, will_topic, will):
            _add(body, field)
        if user:
            _add(body, user)
            if password:
                _add(body, password)
        await self._send(_packet(0x10, body))
        kind, data = await _within(self.read(), t)
        if kind != 0x20 or len(data) != 2:
            raise MQTTError("the broker did not answer CONNECT")
        if data[1]:
            code = data[1]
            raise MQTTError("broker refused: " + (_REFUSED[code] if code < len(_REFUSED) else "code %d" % code))

    async def _send(self, pkt):
        async with self._lock:
            self._w.write(pkt)
            await _within(self._w.drain(), self.timeout_ms)

    async def publish(self, topic, payload, retain=False):
        body = bytearray()
        _add(body, topic)
        body.extend(payload.encode() if isinstance(payload, str) else payload)
        await self._send(_packet(0x31 if retain else 0x30, body))

    async def subscribe(self, topic):
        body = bytearray(b"\x00\x01")  # packet id 1: the only SUBSCRIBE of a session
        _add(body, topic)
        body.append(0)  # QoS 0
        await self._send(_packet(0x82, body))

    async def ping(self):
        await self._send(b"\xc0\x00")

    async def read(self):
        # The next packet as (first byte, body); None as the body when it was
        # larger than _MAX_IN (read past, so the stream stays in step).
        # Raises OSError when the broker closed the connection.
        r = self._r
        head = await r.read(1)
        if not head:
            raise OSError("the broker closed the connection")
        n = shift = 0
        while True:
            b = (await r.readexactly(1))[0]
            n |= (b & 0x7F) << shift
            if not b & 0x80:
                break
            shift += 7
            if shift > 21:
                raise MQTTError("malformed packet length")
        if n > _MAX_IN:
            while n:
                n -= len(await r.readexactly(min(n, _CHUNK)))
            return head[0], None
        return head[0], (await r.readexactly(n) if n else b"")

    async def disconnect(self):
        # A clean DISCONNECT: the broker drops the will (publish "offline"
        # first) and then closes the connection; the caller waits for that
        # (the reader sees it) before it connects again, as a broker that
        # sees the next CONNECT with this client id first drops what it had
        # not read of this one (found with mosquitto on the unix port).
        await self._send(b"\xe0\x00")

    async def close(self):
        w = self._w
        self._w = None
        if w is not None:
            try:
                w.close()
                await _within(w.wait_closed(), self.timeout_ms)  # MicroPython closes only here
            except Exception:
                pass


def parse_publish(first, body):
    # A QoS 0 PUBLISH body -> (topic text, payload bytes, retained).
    n = (body[0] << 8) | body[1]
    i = 2 + n
    if first & 0x06:  # QoS 1/2 carry a packet id (never subscribed for, but allowed)
        i += 2
    return body[2:2 + n].decode(), body[i:], bool(first & 0x01)
