# Who holds motor control (README "Who holds control"), rule by rule on every
# transport that can drive: HTTP, WebSocket, console, BLE. The reproductions
# of issue 20 are named cases. Manual clock; app.check() is the safety task.
import json

from microdot.test_client import TestClient

from esp32motor import ble, http
from esp32motor.console.table import execute
from esp32motor.http import ws
from helpers import AsyncTestCase, make_app


class Http:
    # One HTTP client: its ?client= name makes it a client of its own.
    name = "http"
    beats = True

    def __init__(self, t, client):
        self.t, self.q = t, "client=" + client

    async def _get(self, path):
        r = await self.t.http.get(path + ("&" if "?" in path else "?") + self.q)
        return r.status_code, r.json

    async def drive(self, **m):
        return (await self._get("/motors?" + "&".join("%s=%d" % kv for kv in m.items())))[0] == 200

    async def beat(self, timeout_ms=None):
        return (await self._get("/heartbeat" if timeout_ms is None else "/heartbeat?timeout_ms=%d" % timeout_ms))[0]

    async def read(self):
        await self._get("/motors")
        await self._get("/state")


class Ws:
    name = "websocket"
    beats = True

    def __init__(self, t, client):
        self.c = ws.Client(t.hub, t.nosend)

    async def drive(self, **m):
        m["cmd"] = "motors"
        return (await self.c.handle(json.dumps(m)))["type"] == "reply"

    async def beat(self, timeout_ms=None):
        msg = {"cmd": "heartbeat"}
        if timeout_ms is not None:
            msg["timeout_ms"] = timeout_ms
        r = await self.c.handle(json.dumps(msg))
        return 200 if r["type"] == "reply" else r["status"]

    async def read(self):
        await self.c.handle('{"cmd": "motors"}')  # no motor named: a read
        await self.c.handle('{"cmd": "state"}')


class Console:
    name = "console"
    beats = False

    def __init__(self, t, client):
        self.app = t.app

    async def drive(self, **m):
        ok = True
        for mid, p in m.items():
            ok = (await execute(self.app, ("m%s %d" % (mid, p)).encode()))[0].startswith("motor ") and ok
        return ok

    async def read(self):
        await execute(self.app, b"status")


class Ble:
    name = "ble"
    beats = False

    def __init__(self, t, client):
        self.g, self.app = t.gatt, t.app

    async def drive(self, **m):
        p = list(self.app.state.motors)
        for mid, v in m.items():
            p[self.app.state.motor_ids.index(mid)] = v
        return await self.g.write(ble.MOTORS, bytes(x & 0xFF for x in p))

    async def read(self):
        self.g.read(ble.MOTORS)


TRANSPORTS = (Http, Ws, Console, Ble)
BEATING = (Http, Ws)


class ControlTest(AsyncTestCase):
    def setUp(self):
        self.app = make_app("four_motor")
        self.cmd = self.app.commands
        self.st = self.app.state
        self.http = TestClient(http.create_app(self.app))
        self.hub = ws.Hub(self.app)
        self.gatt = ble.Gatt(self.app)
        self.gatt.update = lambda key, frame, notify: None

    def tearDown(self):
        self.gatt.close()

    async def nosend(self, obj):
        pass

    def later(self, ms):
        # ms of silence in steps of the safety task's period
        for _ in range(ms // 100):
            self.app.board.clock.now += 100
            self.app.check()

    def timeout(self, ms):
        self.cmd.set_setting("motor_timeout_ms", str(ms))

    async def test_reads_never_refresh_the_lease(self):
        # issue 20: a third party polling GET /motors kept a=45 running
        for holder in TRANSPORTS:
            for reader in TRANSPORTS:
                self.setUp()
                self.timeout(300)
                a, b = holder(self, "one"), reader(self, "two")
                self.assertTrue(await a.drive(a=45))
                for _ in range(2):
                    self.later(100)
                    await b.read()
                    await a.read()  # the holder's own reads neither
                self.assertEqual(self.st.motors[0], 45)
                self.later(100)
                self.assertEqual(self.st.motors[0], 0, (holder.name, reader.name))
                self.assertEqual(self.st.last_stop, "timeout")

    async def test_the_holders_commands_refresh_it(self):
        for holder in TRANSPORTS:
            self.setUp()
            self.timeout(300)
            a = holder(self, "one")
            for _ in range(5):
                self.assertTrue(await a.drive(a=45))  # re-asserting the same power counts
                self.later(200)
            self.assertEqual(self.st.motors[0], 45, holder.name)
            self.later(100)
            self.assertEqual(self.st.motors[0], 0, holder.name)

    async def test_only_the_holder_can_end_or_stretch_its_lease(self):
        # issue 20: a WebSocket asked for 400 ms and drove a=33; another
        # client's /heartbeat?timeout_ms=0 cancelled it, 600000 stretched it
        for holder in BEATING:
            for other in TRANSPORTS:
                self.setUp()
                a, b = holder(self, "one"), other(self, "two")
                self.assertEqual(await a.beat(400), 200)
                self.assertTrue(await a.drive(a=33))
                if other.beats:
                    for t in (0, 600000, None):
                        self.assertEqual(await b.beat(t), 409, (holder.name, other.name, t))
                    self.assertEqual(self.cmd.lease_ms, 400)
                await b.read()
                self.later(300)
                if other.beats:
                    self.assertEqual(await b.beat(), 409)  # no refresh either
                self.later(100)
                self.assertEqual(self.st.motors[0], 0, (holder.name, other.name))
                self.assertEqual(self.st.last_stop, "timeout")

    async def test_the_holder_changes_its_own_lease(self):
        for holder in BEATING:
            self.setUp()
            a = holder(self, "one")
            self.assertEqual(await a.beat(400), 200)
            self.assertTrue(await a.drive(a=33))
            self.assertEqual(await a.beat(0), 200)  # ends its request: set and hold
            self.later(5000)
            self.assertEqual(self.st.motors[0], 33)
            self.assertEqual(await a.beat(200), 200)
            self.later(200)
            self.assertEqual(self.st.motors[0], 0, holder.name)

    async def test_stop_works_for_everyone(self):
        for holder in TRANSPORTS:
            for other in TRANSPORTS:
                self.setUp()
                a, b = holder(self, "one"), other(self, "two")
                if holder.beats:
                    await a.beat(5000)
                self.assertTrue(await a.drive(a=50, b=-50))
                self.assertTrue(await b.drive(a=0, b=0, c=0, d=0))
                self.assertEqual(self.st.motors, [0, 0, 0, 0], (holder.name, other.name))
                self.assertEqual(self.cmd.lease_ms, 0)  # a stop ends any timeout request

    async def test_the_stored_timeout_is_a_floor_no_client_lifts(self):
        for holder in BEATING:
            self.setUp()
            self.timeout(300)
            a = holder(self, "one")
            self.assertEqual(await a.beat(600000), 200)
            self.assertEqual(self.cmd.motor_timeout_ms(), 300)
            await a.beat(0)
            self.assertEqual(self.cmd.motor_timeout_ms(), 300)
            self.assertTrue(await a.drive(a=20))
            self.later(300)
            self.assertEqual(self.st.motors[0], 0, holder.name)

    async def test_control_passes_to_whoever_drives(self):
        # the new holder keeps the timeout in force; the old one's heartbeats
        # no longer count
        self.setUp()
        a, b = Ws(self, "one"), Http(self, "two")
        await a.beat(400)
        await a.drive(a=10)
        await b.drive(b=20)
        self.assertEqual(await a.beat(), 409)
        self.assertEqual(await b.beat(), 200)
        self.later(400)
        self.assertEqual(self.st.motors, [0, 0, 0, 0])
        self.assertEqual(self.cmd.holder, None)  # free after the timeout stop
        self.assertEqual(await a.beat(), 200)

    async def test_http_clients_are_told_apart_by_address_and_name(self):
        from microdot import AsyncBytesIO

        api = http.create_app(self.app)

        async def get(path, peer):
            class W:
                data = b""

                def get_extra_info(self, name):
                    return peer

                async def awrite(self, b):
                    W.data += b

                async def aclose(self):
                    pass

            await api.handle_request(AsyncBytesIO(("GET %s HTTP/1.1\r\n\r\n" % path).encode()), W())
            return int(W.data.split(b" ", 2)[1])

        self.assertEqual(await get("/heartbeat?timeout_ms=900", ("10.0.0.5", 50001)), 200)
        self.assertEqual(await get("/motors?a=5", ("10.0.0.5", 50002)), 200)  # a new connection, same client
        self.assertEqual(await get("/heartbeat", ("10.0.0.5", 50003)), 200)
        self.assertEqual(await get("/heartbeat", ("10.0.0.6", 50004)), 409)
        self.assertEqual(await get("/heartbeat?client=robot", ("10.0.0.5", 50005)), 409)
        self.assertEqual(await get("/heartbeat?client=" + "x" * 33, ("10.0.0.5", 50005)), 400)
        self.assertEqual(self.cmd.holder, "http 10.0.0.5")

    async def test_a_websocket_holder_that_leaves_stops_only_its_motors(self):
        a, b = Ws(self, "one"), Http(self, "two")
        await a.drive(a=10)
        await b.drive(b=20)
        self.hub.leave(a.c)
        self.assertEqual(self.st.motors, [10, 20, 0, 0])  # the HTTP client holds control
        a2 = Ws(self, "three")
        await a2.drive(c=30)
        self.hub.leave(a2.c)
        self.assertEqual(self.st.motors, [0, 0, 0, 0])
        self.assertEqual(self.st.last_stop, "websocket disconnect")
