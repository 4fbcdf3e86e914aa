# RFC 6455 framing of /ws (ws_frames.Conn) over an in-memory stream: exact
# reads, every opcode, and the close codes a protocol error fails with.
import unittest

from esp32motor.http import ws_frames as wf
from helpers import AsyncTestCase, ws_frame



def client_frame(op, payload, **kw):
    return ws_frame(op, payload, **kw)


class Stream:
    # readexactly over bytes (EOFError when they run out, as MicroPython's
    # Stream raises); awrite records what the server sent.
    def __init__(self, data):
        self.data = data
        self.out = []

    async def readexactly(self, n):
        if len(self.data) < n:
            self.data = b""
            raise EOFError("stream ended")
        b, self.data = self.data[:n], self.data[n:]
        return b

    async def awrite(self, b):
        self.out.append(bytes(b))


class FramesTest(AsyncTestCase):
    async def messages(self, data):
        # every message until the stream ends or the connection fails
        s = Stream(data)
        c = wf.Conn(s, s)
        got = []
        try:
            while True:
                m = await c.receive()
                if m is not None:
                    got.append(m)
        except EOFError:
            return got, None, s.out
        except wf.Closed as e:
            return got, e, s.out

    async def failed(self, data, code):
        got, e, out = await self.messages(data)
        self.assertTrue(e is not None, data)
        self.assertEqual(e.code, code, (data, e.reason))
        return got

    async def test_text_messages_of_every_length_form(self):
        for n in (0, 1, 125, 126, 300, 512):
            p = b"x" * n
            got, e, out = await self.messages(client_frame(wf.TEXT, p) * 2)
            self.assertEqual(got, [p, p], n)
            self.assertEqual(e, None)

    async def test_every_opcode(self):
        for op in range(16):
            data = client_frame(op, b"hi") + client_frame(wf.TEXT, b"after")
            got, e, out = await self.messages(data)
            if op == wf.TEXT:
                self.assertEqual(got, [b"hi", b"after"])
            elif op in (wf.PING, wf.PONG):
                self.assertEqual(got, [b"after"])
                self.assertEqual(out, [bytes((0x8A, 2)) + b"hi"] if op == wf.PING else [])
            elif op == wf.CLOSE:
                self.assertEqual(e.code, wf.PROTOCOL)
            elif op == wf.BINARY:
                self.assertEqual(e.code, wf.UNSUPPORTED)
            else:  # a continuation outside a message, reserved 3-7 and 11-15
                self.assertEqual(e.code, wf.PROTOCOL, op)
                self.assertEqual(got, [])

    async def test_unmasked_and_rsv_fail(self):
        await self.failed(client_frame(wf.TEXT, b"{}", masked=False), wf.PROTOCOL)
        for rsv in (0x40, 0x20, 0x10):
            await self.failed(client_frame(wf.TEXT, b"{}", rsv=rsv), wf.PROTOCOL)

    async def test_control_frames_over_125_or_fragmented_fail(self):
        await self.failed(client_frame(wf.PING, b"p" * 126), wf.PROTOCOL)
        await self.failed(client_frame(wf.PING, b"p" * 512), wf.PROTOCOL)
        await self.failed(client_frame(wf.PING, b"p", fin=False), wf.PROTOCOL)
        await self.failed(client_frame(wf.CLOSE, b"", fin=False), wf.PROTOCOL)
        got, e, out = await self.messages(client_frame(wf.PING, b"p" * 125))
        self.assertEqual(out, [bytes((0x8A, 125)) + b"p" * 125])

    async def test_too_big_fails_1009_before_reading_it(self):
        await self.failed(client_frame(wf.TEXT, b"x" * 513), wf.TOO_BIG)
        await self.failed(client_frame(wf.TEXT, b"", length=1 << 40), wf.TOO_BIG)
        data = client_frame(wf.TEXT, b"x" * 300, fin=False) + client_frame(wf.CONT, b"y" * 300)
        await self.failed(data, wf.TOO_BIG)

    async def test_fragments_are_joined_with_control_frames_between(self):
        data = (client_frame(wf.TEXT, b'{"cmd":', fin=False) + client_frame(wf.PING, b"")
                + client_frame(wf.CONT, b' "state"', fin=False) + client_frame(wf.CONT, b"}"))
        got, e, out = await self.messages(data)
        self.assertEqual(got, [b'{"cmd": "state"}'])
        data = client_frame(wf.TEXT, b"a", fin=False) + client_frame(wf.TEXT, b"b")
        await self.failed(data, wf.PROTOCOL)

    async def test_close_frames(self):
        got, e, out = await self.messages(client_frame(wf.CLOSE, (1000).to_bytes(2, "big") + b"bye"))
        self.assertEqual(e.code, 1000)
        got, e, out = await self.messages(client_frame(wf.CLOSE, b""))
        self.assertEqual(e.code, None)  # no code: ours carries none either
        self.assertEqual(wf.close_payload(None), b"")
        await self.failed(client_frame(wf.CLOSE, b"\x03"), wf.PROTOCOL)
        for bad in (999, 1005, 1006, 1016, 2999, 5000):
            await self.failed(client_frame(wf.CLOSE, bad.to_bytes(2, "big")), wf.PROTOCOL)

    async def test_a_frame_cut_anywhere_is_the_end_of_the_stream(self):
        data = client_frame(wf.TEXT, b'{"cmd": "motors", "a": 5}')
        for cut in range(len(data)):
            got, e, out = await self.messages(data[:cut])
            self.assertEqual((got, e), ([], None), cut)

    async def test_server_frames(self):
        self.assertEqual(wf.frame(wf.TEXT, b"ok"), b"\x81\x02ok")
        self.assertEqual(wf.frame(wf.TEXT, b"x" * 200)[:4], b"\x81\x7e\x00\xc8")
        self.assertEqual(wf.frame(wf.TEXT, b"x" * 70000)[:10], b"\x81\x7f" + (70000).to_bytes(8, "big"))
        self.assertEqual(wf.close_payload(1008, "API token changed"), b"\x03\xf0API token changed")
        self.assertEqual(len(wf.close_payload(1001, "x" * 300)), 125)


class HandshakeTest(unittest.TestCase):
    def test_accept_of_the_rfc_example(self):
        try:
            import hashlib

            hashlib.sha1
        except (ImportError, AttributeError):
            return  # a VM built without SHA-1 (every board has it)
        self.assertEqual(wf.accept("dGhlIHNhbXBsZSBub25jZQ=="), b"s3pPLMBiTxaQ9kYGzzhZRbK+xOo=")

    def test_upgrade_headers_are_checked(self):
        from esp32motor.errors import CommandError

        good = {"Upgrade": "websocket", "Connection": "keep-alive, Upgrade",
                "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==", "Sec-WebSocket-Version": "13"}
        self.assertEqual(wf.upgrade_key(good), "dGhlIHNhbXBsZSBub25jZQ==")
        for name, value in (("Upgrade", "h2c"), ("Connection", "close"), ("Sec-WebSocket-Key", ""),
                            ("Sec-WebSocket-Version", "8")):
            h = dict(good)
            h[name] = value
            with self.assertRaises(CommandError):
                wf.upgrade_key(h)
