# The REST API through microdot's TestClient, on the real application and
# the simulated board: every example of the API reference, both builds.
import asyncio
import json

from microdot import AsyncBytesIO
from microdot.test_client import TestClient

from esp32motor import http
from esp32motor.wiring import init_i2c
from helpers import AsyncTestCase, make_app

# The command layer's texts, as the API reference gives them.
ANGLE_ERROR = "Angle must be between 0 and 180"
POWER_ERROR = "Power must be between -100 and 100"

SEED_ENDPOINTS_FOUR = [
    "/servo/<angle>",
    "/servo?angle=<0-180>",
    "/motor/a/<power>",
    "/motor/b/<power>",
    "/motor/c/<power>",
    "/motor/d/<power>",
    "/motor/<a|b|c|d>?power=<-100 to 100>",
]


class _Writer:
    def __init__(self):
        self.data = bytearray()
        self.closed = False

    def get_extra_info(self, name):
        return ("127.0.0.1", 1234)

    async def awrite(self, b):
        self.data += b

    async def aclose(self):
        self.closed = True


async def spin(n=20):
    for _ in range(n):
        await asyncio.sleep(0)


class Base(AsyncTestCase):
    mode = "four_motor"

    def setUp(self):
        self.app = make_app(self.mode)
        self.api = http.create_app(self.app)
        self.client = TestClient(self.api)
        self.st = self.app.state
        self.reboots = []
        self.app.commands.reboot_hook = self.reboots.append

    async def get(self, path, status=200, headers=None):
        r = await self.client.get(path, headers=headers)
        self.assertEqual(r.status_code, status, "%s -> %s %s" % (path, r.status_code, r.text))
        return r

    async def json(self, path, status=200):
        r = await self.get(path, status)
        self.assertEqual(r.headers["Content-Type"], "application/json")
        return r.json

    async def raw(self, data):
        # A request as bytes through the server's own connection handler (the
        # path real sockets take): (status, headers, json body).
        w = _Writer()
        await self.api.handle_request(AsyncBytesIO(data), w)
        head, _, body = bytes(w.data).partition(b"\r\n\r\n")
        lines = head.decode().split("\r\n")
        headers = {}
        for ln in lines[1:]:
            k, v = ln.split(": ", 1)
            headers[k] = v
        status = int(lines[0].split()[1])
        self.assertEqual(headers["Content-Type"], "application/json")
        self.assertTrue(w.closed)
        return status, headers, json.loads(body)

    def outputs(self):
        # Everything a rejected request must leave alone, read from the pins.
        pins = self.app.board.pins.state
        return (list(self.st.motors), self.st.servo_angle, self.app.board.bank.applied,
                sorted((k, sorted(v.items())) for k, v in pins.items()))


class SeedFourMotorTest(Base):
    async def test_index_health_config(self):
        body = await self.json("/")
        self.assertEqual(body["status"], "ok")
        self.assertEqual(body["message"], "ESP32 Motor & Servo Controller")
        self.assertEqual(body["endpoints"][:7], SEED_ENDPOINTS_FOUR)
        for added in ("/state", "/ws", "/ui", "/st", "/st/<id>/ping"):
            self.assertTrue(added in body["endpoints"])
        self.assertEqual(await self.json("/health"), {"healthy": True})
        self.assertEqual(
            await self.json("/config"),
            {"motor_mode": "four_motor", "motor_count": 4, "motors": ["a", "b", "c", "d"]},
        )

    async def test_battery_zeroes(self):
        self.assertEqual(await self.json("/battery"), {"voltage": "0.00", "voltage_mv": 0, "percentage": 0})

    async def test_servo_examples(self):
        self.assertEqual(await self.json("/servo/90"), {"angle": 90})
        self.assertEqual(self.app.board.pins.get(self.app.cfg.servo_pin, "pulse_us"), 1500)
        self.assertEqual(await self.json("/servo?angle=45"), {"angle": 45})
        self.assertEqual(self.st.servo_angle, 45)
        self.assertEqual(await self.json("/servo/181", 400), {"error": "Angle must be between 0 and 180"})
        self.assertEqual(await self.json("/servo?angle=abc", 400), {"error": ANGLE_ERROR})
        self.assertEqual(await self.json("/servo", 400), {"error": ANGLE_ERROR})
        self.assertEqual(self.st.servo_angle, 45)

    async def test_motors_examples(self):
        self.assertEqual(await self.json("/motors?a=75&b=75&c=-50&d=-50"), {"a": 75, "b": 75, "c": -50, "d": -50})
        self.assertEqual(self.st.motors, [75, 75, -50, -50])
        self.assertEqual(await self.json("/motors?a=60"), {"a": 60, "b": None, "c": None, "d": None})
        self.assertEqual(self.st.motors, [60, 75, -50, -50])  # omitted motors keep their power
        self.assertEqual(await self.json("/motors?a=0&b=0"), {"a": 0, "b": 0, "c": None, "d": None})
        self.assertEqual(self.st.motors, [0, 0, -50, -50])

    async def test_motors_all_at_once(self):
        before = self.app.board.bank.applied
        await self.json("/motors?a=10&b=20&c=30&d=40")
        self.assertEqual(self.app.board.bank.applied, before + 1)
        self.assertEqual(self.app.board.bank.reading(3), (26214, 1, 0))

    async def test_motor_examples(self):
        self.assertEqual(await self.json("/motor/a/75"), {"motor": "a", "power": 75})
        self.assertEqual(await self.json("/motor/b/-50"), {"motor": "b", "power": -50})
        self.assertEqual(self.app.board.bank.reading(1), (32767, 0, 1))
        self.assertEqual(await self.json("/motor/a/0"), {"motor": "a", "power": 0})
        self.assertEqual(await self.json("/motor/a?power=80"), {"motor": "a", "power": 80})
        self.assertEqual(await self.json("/motor/d/-100"), {"motor": "d", "power": -100})
        self.assertEqual(self.st.motors, [80, -50, 0, -100])

    async def test_motor_errors(self):
        before = self.outputs()
        self.assertEqual(await self.json("/motor/a/101", 400), {"error": POWER_ERROR})
        self.assertEqual(await self.json("/motor/a?power=", 400), {"error": POWER_ERROR})
        self.assertEqual(await self.json("/motor/a", 400), {"error": POWER_ERROR})
        self.assertTrue("Invalid motor id" in (await self.json("/motor/x/5", 400))["error"])
        self.assertEqual(await self.json("/nope", 404), {"error": "Not found (GET / lists the endpoints)"})
        r = await self.client.post("/motor/a/5")
        self.assertEqual((r.status_code, r.headers["Content-Type"]), (405, "application/json"))
        self.assertTrue("GET" in r.json["error"])
        self.assertEqual(self.outputs(), before)

    async def test_radio_ble_answers_then_reboots(self):
        self.app.settings.update({"radio_mode": "wifi"})
        self.assertEqual(await self.json("/radio/ble"), {"ok": True, "mode": "ble", "rebooting": True})
        self.assertEqual(self.app.settings.get("radio_mode"), "ble")
        self.assertEqual(self.reboots, ["radio mode ble"])  # after the body was written

    async def test_state_snapshot(self):
        await self.get("/motors?a=5&d=-5")
        await self.get("/servo/10")
        s = await self.json("/state")
        self.assertEqual(s["motors"], {"a": 5, "b": 0, "c": 0, "d": -5})
        self.assertEqual(s["servo"], {"angle": 10})
        self.assertEqual(s["config"]["motor_count"], 4)
        self.assertEqual(s["battery"]["voltage_mv"], 0)
        for key in ("radio", "st", "last_stop", "uptime_ms", "free_heap"):
            self.assertTrue(key in s)
        self.assertEqual(sorted(s["radio"]), ["active", "ip", "mode", "wifi"])
        self.assertEqual(sorted(s["st"]), ["bridge", "bus", "codec", "errors", "ids", "poll", "telemetry"])

    async def test_page_for_browsers(self):
        r = await self.get("/", headers={"Accept": "text/html,application/xhtml+xml,*/*;q=0.8"})
        self.assertTrue(r.headers["Content-Type"].startswith("text/html"))
        self.assertTrue(b"<html" in r.body)
        r2 = await self.get("/ui")
        self.assertEqual(r2.body, r.body)
        self.assertTrue(len(r.body) < 24 * 1024)
        r3 = await self.get("/", headers={"Accept": "application/json"})
        self.assertEqual(r3.json["status"], "ok")


class SeedTwoMotorTest(Base):
    mode = "two_motor"

    async def test_index_lists_only_a_b(self):
        e = (await self.json("/"))["endpoints"]
        self.assertEqual(
            e[:5],
            ["/servo/<angle>", "/servo?angle=<0-180>", "/motor/a/<power>", "/motor/b/<power>",
             "/motor/<a|b>?power=<-100 to 100>"],
        )
        self.assertFalse(any("/motor/c" in x or "/motor/d" in x for x in e))
        self.assertEqual(await self.json("/config"), {"motor_mode": "two_motor", "motor_count": 2, "motors": ["a", "b"]})

    async def test_battery(self):
        init_i2c(self.app)
        t = asyncio.create_task(self.app.battery_task())
        await spin()
        t.cancel()
        await spin(2)
        self.assertEqual(await self.json("/battery"), {"voltage": "11.72", "voltage_mv": 11720, "percentage": 57})

    async def test_motors_examples(self):
        self.assertEqual(await self.json("/motors?a=75&b=-50"), {"a": 75, "b": -50})
        self.assertEqual(await self.json("/motors?a=60"), {"a": 60, "b": None})
        self.assertEqual(self.st.motors, [60, -50])
        # c and d are unknown parameters in this build: ignored
        self.assertEqual(await self.json("/motors?a=1&c=5&d=zz"), {"a": 1, "b": None})
        self.assertEqual(await self.json("/motors?a=0&b=0"), {"a": 0, "b": 0})
        self.assertEqual(self.app.board.pins.get(self.app.cfg.stby_pin, "value"), 0)

    async def test_motor_c_is_400(self):
        before = self.outputs()
        body = await self.json("/motor/c/5", 400)
        self.assertTrue("two_motor" in body["error"])
        await self.json("/motor/d?power=5", 400)
        self.assertEqual(self.outputs(), before)


class EdgeTableTest(Base):
    async def test_accepted_integers(self):
        for path, body in (
            ("/motor/a/+5", {"motor": "a", "power": 5}),
            ("/motor/a/-0", {"motor": "a", "power": 0}),
            ("/motor/a/007", {"motor": "a", "power": 7}),
            ("/motor/b?power=-100", {"motor": "b", "power": -100}),
            ("/motors?a=%2B5&b=007", {"a": 5, "b": 7, "c": None, "d": None}),
            ("/motors?a=1&x=junk&A=9", {"a": 1, "b": None, "c": None, "d": None}),
            ("/motors", {"a": None, "b": None, "c": None, "d": None}),
            ("/servo/+90", {"angle": 90}),
            ("/servo/007", {"angle": 7}),
            ("/servo?angle=180&other=1", {"angle": 180}),
            ("/health?x=1", {"healthy": True}),
            ("/config?motors=zz", {"motor_mode": "four_motor", "motor_count": 4, "motors": ["a", "b", "c", "d"]}),
            ("/battery?v=9", {"voltage": "0.00", "voltage_mv": 0, "percentage": 0}),
        ):
            self.assertEqual(await self.json(path), body, path)

    async def test_rejected_change_nothing(self):
        await self.get("/motors?a=10&b=20&c=30&d=40")
        await self.get("/servo/33")
        before = self.outputs()
        long_number = "1" * 1500
        for path, status, error in (
            ("/motor/a/101", 400, POWER_ERROR),
            ("/motor/a/-101", 400, POWER_ERROR),
            ("/motor/a/1.5", 400, POWER_ERROR),
            ("/motor/a/5.0", 400, POWER_ERROR),
            ("/motor/a/0x10", 400, POWER_ERROR),
            ("/motor/a/1e2", 400, POWER_ERROR),
            ("/motor/a/--5", 400, POWER_ERROR),
            ("/motor/a/%2035", 400, POWER_ERROR),
            ("/motor/a/" + long_number, 400, POWER_ERROR),
            ("/motor/a/99999999999999999999999", 400, POWER_ERROR),
            ("/motor/a?power=", 400, POWER_ERROR),
            ("/motor/a?power=+5", 400, POWER_ERROR),  # URL encoding: '+' is a space
            ("/motor/a?power=1&power=2", 400, "Parameter 'power' given more than once"),
            ("/motor/e/5", 400, None),
            ("/motor/ab/5", 400, None),
            ("/motor/%61/5", 400, None),
            ("/motors?a=5&b=101", 400, POWER_ERROR),
            ("/motors?a=5&b=", 400, POWER_ERROR),
            ("/motors?a=5&a=6", 400, "Parameter 'a' given more than once"),
            ("/motors?a=%00", 400, POWER_ERROR),
            ("/motors?b=1&d=+", 400, POWER_ERROR),
            ("/servo/-0", 400, ANGLE_ERROR),
            ("/servo/-1", 400, ANGLE_ERROR),
            ("/servo/256", 400, ANGLE_ERROR),
            ("/servo/1.5", 400, ANGLE_ERROR),
            ("/servo?angle=", 400, ANGLE_ERROR),
            ("/servo?angle=1&angle=2", 400, "Parameter 'angle' given more than once"),
            ("/servo/" + long_number, 400, ANGLE_ERROR),
            ("/motor/a/", 404, None),
            ("/motors/", 404, None),
            ("/motor/a/5/6", 404, None),
            ("/" + "x" * 1900, 404, None),
            ("/%zz%", 404, None),
        ):
            body = await self.json(path, status)
            self.assertTrue(isinstance(body.get("error"), str), path)
            if error:
                self.assertEqual(body["error"], error, path)
            self.assertEqual(self.outputs(), before, path)

    async def test_wrong_methods(self):
        before = self.outputs()
        for method in ("POST", "PUT", "DELETE", "PATCH", "HEAD", "OPTIONS", "TRACE"):
            for path in ("/motor/a/50", "/motors?a=50", "/servo/90", "/radio/ble", "/"):
                r = await self.client.request(method, path)
                self.assertEqual(r.status_code, 405, method + " " + path)
                self.assertEqual(r.headers.get("Allow"), "GET")
        self.assertEqual(self.outputs(), before)
        self.assertEqual(self.reboots, [])
        r = await self.client.request("POST", "/no/such/path")
        self.assertEqual(r.status_code, 404)

    async def test_body_too_large(self):
        r = await self.client.request("GET", "/motor/a/5", body=b"x" * 300)
        self.assertEqual(r.status_code, 413)
        self.assertEqual(r.json["error"], "Request too large (the API takes no body)")
        self.assertEqual(self.st.motors, [0, 0, 0, 0])


class RawRequestTest(Base):
    # What microdot cannot parse is refused before it tries: 400 JSON, no
    # traceback, nothing moves.
    async def test_malformed_heads(self):
        await self.get("/motor/a/10")
        before = self.outputs()
        for data, error in (
            (b"GET /motors?a=%FF HTTP/1.1\r\n\r\n", "Malformed request"),
            (b"GET /motors?a=%zz HTTP/1.1\r\n\r\n", "Malformed request"),
            (b"GET /servo?%=1&angle=%4 HTTP/1.1\r\n\r\n", None),
            (b"GET /motor/a/5 HTTP/1.1\r\nNoColonHere\r\n\r\n", "Malformed request"),
            (b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: x\r\n\r\n", "Malformed request"),
            (b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: -5\r\n\r\n", "Malformed request"),
            (b"GET /motor/a/5\r\n\r\n", "Malformed request"),
            (b"GET /motor/a/5 HTTP\r\n\r\n", "HTTP version must be HTTP/1.0 or HTTP/1.1"),
            # issue 20: strict request lines and lengths
            (b"GET /motor/a/5 HTTP/9.9\r\n\r\n", "HTTP version must be HTTP/1.0 or HTTP/1.1"),
            ("GET\u2028/motor/a/5\u2028HTTP/1.1\r\n\r\n".encode(), "Malformed request"),
            ("GET\u00a0/motor/a/5 HTTP/1.1\r\n\r\n".encode(), "Malformed request"),
            (b"GET\x0b/motor/a/5 HTTP/1.1\r\n\r\n", "Malformed request"),
            (b"GET /motor/a/5 HTTP/1.1 x\r\n\r\n", "Malformed request"),
            (b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: 1_0\r\n\r\n0123456789", "Malformed request"),
            (b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: +5\r\n\r\n01234", "Malformed request"),
            (b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: 0x5\r\n\r\n01234", "Malformed request"),
            (b"GET /motor/a/5 HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n",
             "Transfer-Encoding is not supported (the API takes no body)"),
            (b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: 5\r\n\r\nab", "Incomplete request"),
            (b"\xff\xfe /motor/a/5 HTTP/1.1\r\n\r\n", "Malformed request"),
            (b"GET /motor/a/5 HTTP/1.1\r\n", "Incomplete request"),
            (b"GET /" + b"9" * 3000 + b" HTTP/1.1\r\n\r\n", "Request head too large (max 2048 bytes)"),
            (b"GET /motor/a/5 HTTP/1.1\r\n" + b"X-Pad: yyyyyyyy\r\n" * 200 + b"\r\n",
             "Request head too large (max 2048 bytes)"),
        ):
            status, headers, body = await self.raw(data)
            self.assertEqual(status, 400, data[:40])
            if error:
                self.assertEqual(body, {"error": error})
            self.assertEqual(self.outputs(), before, data[:40])

    async def test_good_request_and_body_limit(self):
        status, headers, body = await self.raw(b"GET /motors?a=%2B5&b=-7 HTTP/1.1\r\nHost: x\r\n\r\n")
        self.assertEqual((status, body), (200, {"a": 5, "b": -7, "c": None, "d": None}))
        status, headers, body = await self.raw(b"GET /motor/c/9 HTTP/1.0\n\n")  # bare LF
        self.assertEqual((status, body), (200, {"motor": "c", "power": 9}))
        status, _, body = await self.raw(b"GET /motor/a/1 HTTP/1.1\r\nContent-Length: 99999\r\n\r\n")
        self.assertEqual(status, 413)
        status, _, body = await self.raw(b"POST /motor/a/1 HTTP/1.1\r\nContent-Length: 3\r\n\r\nabc")
        self.assertEqual(status, 405)
        status, _, body = await self.raw(b"GET /motor/d/2 HTTP/1.1\r\nContent-Length: 3\r\nX: y\t\r\n\r\nabc")
        self.assertEqual(status, 200)  # a body that arrived whole is read and ignored
        status, _, body = await self.raw(b"GET\t/motor/d/0\tHTTP/1.1\r\n\r\n")  # HTAB separates too
        self.assertEqual(status, 200)
        self.assertEqual(self.st.motors, [5, -7, 9, 0])  # d: 2, then 0
