# HTTP /settings, /heartbeat, the optional API token, and the WebSocket
# disconnect stop, through microdot's TestClient on the real application.
import json

from esp32motor.http import ws
from esp32motor.clients import same
from test_http_api import Base

UNAUTHORIZED = "Missing or wrong API token (send Authorization: Bearer <token> or ?token=<token>)"


class SettingsHttpTest(Base):
    async def test_get_every_setting_masked(self):
        self.app.commands.set_wifi("net", "pw-unique-3")
        body = await self.json("/settings")
        for name in ("motor_timeout_ms", "ble_disconnect_stop", "low_battery_mv", "api_token", "hostname", "watchdog_s"):
            self.assertTrue(name in body, name)
        self.assertEqual(body["wifi_password"], "********")
        self.assertFalse("pw-unique-3" in json.dumps(body))

    async def test_set_through_query(self):
        body = await self.json("/settings?motor_timeout_ms=400&ble_disconnect_stop=0")
        self.assertEqual((body["motor_timeout_ms"], body["ble_disconnect_stop"]), (400, False))
        self.assertEqual(self.app.commands.motor_timeout_ms(), 400)

    async def test_rejected_changes_nothing(self):
        before = self.app.settings.public()
        for q, error in (
            ("motor_timeout_ms=1.5", "motor_timeout_ms must be between 0 and 600000"),
            ("motor_timeout_ms=100&watchdog_s=-1", "watchdog_s must be between 0 and 3600"),
            ("nope=1", "Unknown setting 'nope'"),
            ("hostname=a&hostname=b", "Parameter 'hostname' given more than once"),
            ("board=x", "board is set by the build or deploy tool"),
        ):
            self.assertEqual(await self.json("/settings?" + q, 400), {"error": error})
        self.assertEqual(self.app.settings.public(), before)

    async def test_heartbeat_endpoint(self):
        self.assertEqual(await self.json("/heartbeat?timeout_ms=700"), {"ok": True, "timeout_ms": 700})
        self.assertEqual(await self.json("/heartbeat?timeout_ms=x", 400),
                         {"error": "timeout_ms must be between 0 and 600000"})


class TokenTest(Base):
    def setUp(self):
        Base.setUp(self)
        self.app.commands.set_setting("api_token", "s3cret-token")

    async def test_health_stays_open_the_rest_needs_the_token(self):
        await self.json("/health")
        # the controller page itself holds no data: it loads, then asks for the token
        self.assertEqual((await self.get("/ui")).headers["Content-Type"], "text/html; charset=UTF-8")
        await self.get("/", headers={"Accept": "text/html"})
        for path in ("/", "/config", "/state", "/settings", "/motor/a/50", "/motors?a=5", "/nope",
                     "/settings?api_token=", "/radio/ble", "/st/all?1=100", "/ws"):
            before = (self.outputs(), self.app.settings.public(), len(self.reboots))
            r = await self.get(path, 401)
            self.assertEqual(r.json, {"error": UNAUTHORIZED})
            self.assertEqual((self.outputs(), self.app.settings.public(), len(self.reboots)), before, path)
        for bad in ("Bearer wrong", "Bearer s3cret-tokenX", "Bearer s3cret-toke", "Basic s3cret-token", "s3cret-token"):
            await self.get("/motor/a/50", 401, headers={"Authorization": bad})
        await self.get("/motor/a/50?token=nope", 401)
        await self.get("/motor/a/50?token=s3cret-token&token=s3cret-token", 401)
        self.assertEqual(self.st.motors[0], 0)

    async def test_right_token_either_way(self):
        r = await self.get("/motor/a/50", headers={"Authorization": "Bearer s3cret-token"})
        self.assertEqual(r.json, {"motor": "a", "power": 50})
        self.assertEqual((await self.json("/motors?a=-5&token=s3cret-token")), {"a": -5, "b": None, "c": None, "d": None})
        body = await self.json("/settings?token=s3cret-token")
        self.assertEqual(body["api_token"], "********")
        # Clearing it (with the token) opens the API again, live.
        await self.json("/settings?api_token=&token=s3cret-token")
        await self.json("/config")

    async def test_bearer_in_any_case(self):
        r = await self.get("/motor/a/50", headers={"Authorization": "bearer s3cret-token"})
        self.assertEqual(r.json, {"motor": "a", "power": 50})

    def test_constant_time_compare(self):
        self.assertTrue(same("abc", "abc"))
        for other in ("abd", "ab", "abcd", "", "\u00e9bc"):
            self.assertFalse(same("abc", other), other)


class WsStopTest(Base):
    mode = "two_motor"

    def setUp(self):
        Base.setUp(self)
        self.hub = ws.Hub(self.app)

    def ws_client(self):
        async def send(obj):
            pass

        c = ws.Client(self.hub, send)
        return c

    async def test_last_driver_leaving_stops_the_motors(self):
        hub = self.hub
        a, b, watcher = self.ws_client(), self.ws_client(), self.ws_client()
        await a.handle('{"cmd": "motors", "a": 40}')
        await b.handle('{"cmd": "motors", "b": 40}')
        hub.leave(a)
        hub.leave(watcher)
        self.assertEqual(self.st.motors, [40, 40])
        hub.leave(b)
        self.assertEqual(self.st.motors, [0, 0])
        self.assertEqual(self.st.last_stop, "websocket disconnect")
        self.assertEqual(self.app.board.bank.reading(1), (0, 0, 0))

    async def test_page_timeout_request_ends_with_the_page(self):
        c = self.ws_client()
        r = await c.handle('{"cmd": "heartbeat", "timeout_ms": 1500}')
        self.assertEqual(r["result"], {"ok": True, "timeout_ms": 1500})
        self.assertEqual(self.app.commands.motor_timeout_ms(), 1500)
        self.hub.leave(c)
        self.assertEqual(self.app.commands.motor_timeout_ms(), 0)
