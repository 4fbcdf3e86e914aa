# The REST API's cold parts are forgotten after the request that loaded
# them (esp32motor.release) and answer again, the same, on the next: the
# setup routes, the refusals, the update's routes (never while an upload is
# in flight), the WebSocket's parts once its last client has left.
import asyncio
import json
import sys

from esp32motor import VERSION, http
from helpers import ws_frame
from simulator import sha1
from test_http_api import Base
from test_ota import KEY, Stream, bundle
from test_ota import _Writer as OtaWriter
from test_ota import Base as OtaBase

SETUP = "esp32motor.http.setup"
ERRORS = "esp32motor.http.errors"
OTA = "esp32motor.http.ota"
CLIENTS = "esp32motor.clients"
WS = ("esp32motor.http.ws", "esp32motor.http.ws_frames")
# what an update loads (test_ota.py imports some of them for its own checks)
UPDATE = ("esp32motor.ota.status", "esp32motor.ota.receive", "esp32motor.ota.format", "esp32motor.ota.firmware",
          "esp32motor.ota.appslot")
NOT_FOUND = {"error": "Not found (GET / lists the endpoints)"}


def unload(case, names):
    # As on a board that has not loaded them: names leave sys.modules (and
    # their face) for the test; what was there comes back after it.
    kept = {}
    for n in names:
        if n in sys.modules:
            kept[n] = sys.modules.pop(n)
            face, _, short = n.rpartition(".")
            if short in sys.modules[face].__dict__:
                delattr(sys.modules[face], short)

    def restore():
        for n, m in kept.items():
            sys.modules[n] = m
            face, _, short = n.rpartition(".")
            setattr(sys.modules[face], short, m)

    case.addCleanup(restore)


def loaded(names):
    return [n for n in names if n in sys.modules]


class ColdRoutesTest(Base):
    def setUp(self):
        Base.setUp(self)
        unload(self, (SETUP, ERRORS, OTA) + UPDATE + WS)

    async def test_setup_routes_answer_again_after_being_forgotten(self):
        self.app.settings.update({"radio_mode": "wifi"})
        for path in ("/", "/config", "/settings", "/settings?motor_timeout_ms=500", "/radio/ble"):
            first = await self.json(path)
            self.assertEqual(loaded((SETUP,)), [], path)
            self.assertFalse("setup" in http.__dict__, path)
            self.assertEqual(await self.json(path), first, path)
            self.assertEqual(loaded((SETUP,)), [], path)
        self.assertEqual(self.app.settings.get("motor_timeout_ms"), 500)
        self.assertEqual(self.reboots, ["radio mode ble", "radio mode ble"])  # each after its answer
        page = await self.client.get("/ui")
        self.assertEqual(loaded((SETUP,)), [])
        again = await self.client.get("/ui")
        self.assertEqual((page.status_code, again.status_code), (200, 200))
        self.assertEqual(again.headers["Content-Type"], "text/html; charset=UTF-8")
        self.assertEqual(again.body, page.body)
        self.assertTrue(page.body.startswith(b"<!doctype html>"))

    async def test_refusals_answer_again_after_being_forgotten(self):
        before = self.outputs()
        unload(self, (CLIENTS,))
        for _ in range(2):
            self.assertEqual(await self.json("/nope", 404), NOT_FOUND)
            self.assertEqual(loaded((ERRORS, CLIENTS)), [])  # (clients.py: only a refusal that drains)
            self.assertEqual(await self.json("/servo/999", 400), {"error": "Angle must be between 0 and 180"})
            self.assertEqual(loaded((ERRORS, CLIENTS)), [])
            r = await self.client.post("/motor/a/5")
            self.assertEqual((r.status_code, r.headers["Allow"]), (405, "GET"))
            self.assertEqual(r.json, {"error": "Method not allowed (the API takes GET only)"})
            self.assertEqual(loaded((ERRORS, CLIENTS)), [])
        for _ in range(2):
            status, headers, body = await self.raw(b"GET / HTTP/2.0\r\n\r\n")  # refused in its head
            self.assertEqual((status, body), (400, {"error": "HTTP version must be HTTP/1.0 or HTTP/1.1"}))
            self.assertEqual(loaded((ERRORS,)), [])
        self.assertEqual(self.outputs(), before)

    async def test_token_refusal_answers_again(self):
        await self.json("/settings?api_token=secret")
        for _ in range(2):
            r = await self.client.get("/state")
            self.assertEqual((r.status_code, r.headers["WWW-Authenticate"]), (401, "Bearer"))
            self.assertTrue(r.json["error"].startswith("Missing or wrong API token"))
            self.assertEqual(loaded((ERRORS, SETUP)), [])
        r = await self.client.get("/state", headers={"Authorization": "Bearer secret"})
        self.assertEqual(r.status_code, 200)

    async def test_ota_status_answers_again_after_being_forgotten(self):
        first = await self.json("/ota")
        self.assertEqual((first["version"], first["enabled"]), (VERSION, False))
        self.assertEqual(loaded((OTA,) + UPDATE), [])
        self.assertEqual(await self.json("/ota"), first)
        self.assertEqual(loaded((OTA,) + UPDATE), [])
        r = await self.json("/ota/rollback", 409)  # nothing to roll back to: a refusal, all forgotten too
        self.assertEqual(r, {"error": "Nothing to roll back to: no update was installed over the air"})
        self.assertEqual(loaded((OTA, SETUP, ERRORS) + UPDATE), [])

    async def test_what_the_app_had_loaded_stays(self):
        # An update on probation holds ota/status.py: GET /ota leaves it loaded.
        from esp32motor.ota import status as held

        await self.json("/ota")
        self.assertIs(sys.modules["esp32motor.ota.status"], held)
        self.assertEqual(loaded((OTA,)), [])


class UploadInFlightTest(OtaBase):
    def setUp(self):
        OtaBase.setUp(self)
        unload(self, (SETUP, ERRORS, OTA) + UPDATE)

    async def test_polling_the_status_during_an_upload_keeps_its_modules(self):
        data = bundle()
        gate = asyncio.Event()
        head = b"POST /ota/bundle HTTP/1.1\r\nContent-Length: %d\r\n\r\n" % len(data)
        half = len(data) // 2

        def body():
            yield head + data[:half]
            yield b""  # (a generator cannot wait: Held waits at this empty piece)
            yield data[half:]

        stream = Held(gate, body())
        up = asyncio.create_task(self.send(stream))
        for _ in range(200):
            if self.app.ota_busy is not None and stream.waiting:
                break
            await asyncio.sleep(0)
        self.assertTrue(stream.waiting and self.app.ota_busy is not None)
        held = loaded((OTA,) + UPDATE)
        for _ in range(2):
            status, s = await self.get("/ota")
            self.assertEqual((status, s["progress"]["kind"], s["progress"]["total"]), (200, "bundle", len(data)))
            self.assertEqual(loaded((OTA,) + UPDATE), held)  # the upload's, kept
        self.assertTrue(OTA in held and "esp32motor.ota.receive" in held and "esp32motor.ota.status" in held)
        gate.set()
        status, body = await up
        self.assertEqual((status, body["ok"], body["version"]), (200, True, "0.2.0"))
        self.assertEqual(self.reboots, ["ota bundle"])
        self.assertEqual(loaded((OTA, SETUP) + UPDATE), [])  # forgotten after it

    async def test_a_refused_upload_forgets_the_receiver(self):
        self.app.settings.update({"ota_key": KEY})
        for _ in range(2):
            status, body = await self.post("/ota/bundle", bundle(key="not-the-key"))
            self.assertEqual(status, 403, body)
            self.assertEqual(loaded((OTA, ERRORS) + UPDATE), [])
        status, body = await self.post("/ota/bundle", bundle())
        self.assertEqual((status, body["ok"]), (200, True))


class Held(Stream):
    # A client that stops sending at an empty piece until gate is set.
    def __init__(self, gate, parts):
        Stream.__init__(self, parts)
        self.gate = gate
        self.waiting = False

    async def read(self, n=-1):
        b = await Stream.read(self, n)
        while not b and self.parts:  # the empty piece: wait, then the rest
            self.waiting = True
            await self.gate.wait()
            self.waiting = False
            b = await Stream.read(self, n)
        return b


class Pipe:
    # The client's side of a /ws connection: what the test sends, read by the
    # server as a stream; close() is the client's end.
    def __init__(self, data=b""):
        self.buf = data
        self.eof = False
        self.ev = asyncio.Event()

    def send(self, data):
        self.buf += data
        self.ev.set()

    def close(self):
        self.eof = True
        self.ev.set()

    async def _wait(self, n):
        while len(self.buf) < n and not self.eof:
            self.ev.clear()
            await self.ev.wait()

    async def read(self, n=-1):
        await self._wait(1)
        n = len(self.buf) if n < 0 else min(n, len(self.buf))
        b, self.buf = self.buf[:n], self.buf[n:]
        return b

    async def readexactly(self, n):
        await self._wait(n)
        if len(self.buf) < n:
            raise EOFError
        return await self.read(n)


class Writer(OtaWriter):
    # The server's side of the connection, as in test_ota.py, read as frames.
    def messages(self):
        # The JSON of every text frame the server sent after its 101 head.
        out = []
        data = bytes(self.data)
        b = data[data.find(b"\r\n\r\n") + 4:]
        while len(b) >= 2:
            n, h = b[1] & 0x7F, 2
            if n == 126:
                n, h = int.from_bytes(b[2:4], "big"), 4
            if b[0] & 0x0F == 1:
                out.append(json.loads(b[h:h + n]))
            b = b[h + n:]
        return out


class WebSocketPartsTest(Base):
    def setUp(self):
        Base.setUp(self)
        unload(self, WS)
        if sha1.install():  # the VM: the sample key's digest stands in for SHA-1
            self.addCleanup(sys.modules.pop, "hashlib")

    def open(self):
        # -> (the client's pipe, the server's writer, its connection task)
        pipe = Pipe(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: "
                    + sha1.KEY + b"\r\nSec-WebSocket-Version: 13\r\n\r\n")
        w = Writer()
        return pipe, w, asyncio.create_task(self.api.handle_request(pipe, w))

    async def until(self, w, want):
        for _ in range(500):
            got = [m for m in w.messages() if m.get("type") == want]
            if got:
                return got
            await asyncio.sleep(0)
        self.fail("no %s message: %r" % (want, w.data))

    async def test_the_parts_go_with_the_last_client_and_come_back_with_the_next(self):
        observers = len(self.st._observers)
        for n in range(2):
            pipe, w, task = self.open()
            pipe.send(ws_frame(1, b'{"cmd": "motors", "a": 30, "id": 7}'))
            r = await self.until(w, "reply")
            self.assertEqual(r, [{"type": "reply", "cmd": "motors", "id": 7,
                                  "result": {"a": 30, "b": None, "c": None, "d": None}}])
            self.assertTrue(bytes(w.data).startswith(b"HTTP/1.1 101 Switching Protocols\r\n"))
            self.assertTrue(b"Sec-WebSocket-Accept: " + sha1.ACCEPT + b"\r\n" in bytes(w.data))
            self.assertEqual(loaded(WS), list(WS))
            pipe.send(ws_frame(8, (1000).to_bytes(2, "big")))
            pipe.close()
            await task
            self.assertEqual(self.st.motors, [0, 0, 0, 0], n)  # it held control and left: stopped
            self.assertEqual(loaded(WS), [], n)
            self.assertEqual((self.api.hub, len(self.st._observers)), (None, observers), n)

    async def test_the_parts_stay_while_a_client_is_left(self):
        a, wa, ta = self.open()
        b, wb, tb = self.open()
        await self.until(wa, "state")
        await self.until(wb, "state")
        a.close()
        await ta
        self.assertEqual(loaded(WS), list(WS))
        self.assertEqual(len(self.api.hub.clients), 1)
        self.app.commands.set_setting("api_token", "new")  # the hub still closes what is open
        await tb
        self.assertTrue(b"\x88" in wb.data and b"API token changed" in wb.data)
        self.assertEqual((loaded(WS), self.api.hub), ([], None))

    async def test_a_client_that_fails_to_start_leaves_nothing_behind(self):
        # Its pusher cannot start (a MemoryError on a board short of heap):
        # the connection ends, and nothing of it stays registered (the state's
        # observers, the hub's clients, a watcher polling them for ever); the
        # next client is served as usual.
        observers = len(self.st._observers)
        from esp32motor.http import ws  # (the module the server loads for /ws)

        failed = []

        def pusher(client):
            failed.append(client)
            raise MemoryError("memory allocation failed, allocating 136 bytes")

        real, ws.Client.pusher = ws.Client.pusher, pusher
        try:
            pipe, w, task = self.open()
            for _ in range(200):
                if failed and self.api.hub is None:  # its session is over
                    break
                await asyncio.sleep(0)
        finally:
            ws.Client.pusher = real
        pipe.close()
        await task
        hub = failed[0].hub
        self.assertEqual((len(self.st._observers), hub.clients), (observers, []))
        for _ in range(20):  # the watcher's turns (the manual clock: each of its sleeps is one)
            await asyncio.sleep(0)
        self.assertIsNone(hub.watcher)
        self.assertEqual((loaded(WS), self.api.hub), ([], None))
        pipe, w, task = self.open()
        self.assertEqual((await self.until(w, "state"))[0]["type"], "state")
        pipe.close()
        await task
        self.assertEqual(len(self.st._observers), observers)

    async def test_a_plain_get_of_ws_forgets_the_parts(self):
        for _ in range(2):
            r = await self.client.get("/ws")
            self.assertEqual(r.status_code, 400)
            self.assertTrue(r.json["error"].startswith("/ws needs a WebSocket upgrade"))
            self.assertEqual((loaded(WS), self.api.hub), ([], None))
