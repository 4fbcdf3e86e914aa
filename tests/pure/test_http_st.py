# The ST3215 endpoints through microdot's TestClient, on the simulated
# board's virtual servos (the real driver and codec underneath).
import asyncio

from microdot.test_client import TestClient

from esp32motor import http
from esp32motor.wiring import init_st
from helpers import AsyncTestCase, make_app

# The command layer's texts, as the API reference gives them.
ST_ID_ERROR = "ST3215 id must be between 1 and 253"
ST_POSITION_ERROR = "Position must be between 0 and 4095"


def goal(vbus, sid):
    return vbus.servo(sid)._get16(42)  # the servo's goal position register


class StHttpTest(AsyncTestCase):
    # Set up inside each test: the VM's unittest has no asyncSetUp.
    async def ready(self, bus=True):
        self.app = make_app()
        if bus:
            init_st(self.app)  # driver, boot scan
            self.vbus = self.app.board.stbus
            for _ in range(200):
                if self.app.state.st_ids:
                    break
                await asyncio.sleep(0)
        self.client = TestClient(http.create_app(self.app))

    def tearDown(self):
        if getattr(self, "app", None):
            self.app.shutdown("test")

    async def json(self, path, status=200):
        r = await self.client.get(path)
        self.assertEqual(r.status_code, status, "%s -> %s %s" % (path, r.status_code, r.text))
        self.assertEqual(r.headers["Content-Type"], "application/json")
        return r.json

    async def test_list_scan_state_ping(self):
        await self.ready()
        self.assertEqual(await self.json("/st"), {"ids": [1, 2, 3]})
        self.assertEqual(await self.json("/st/scan?from=2&to=3"), {"ids": [2, 3]})
        self.assertEqual(await self.json("/st"), {"ids": [2, 3]})
        self.assertEqual(await self.json("/st/scan"), {"ids": [1, 2, 3]})  # 1-20 by default
        s = await self.json("/st/2")
        for key in ("position", "speed", "load", "voltage", "temperature", "moving"):
            self.assertTrue(key in s, key)
        self.assertEqual((s["id"], s["position"]), (2, 2048))
        self.assertEqual(self.app.state.st_state[:3], (2, 0, 2048))  # what BLE's ST State reads
        self.assertEqual((await self.json("/st/3/ping"))["id"], 3)

    async def test_moves_torque_setid(self):
        await self.ready()
        r = await self.json("/st/1/pos/1000?speed=500&acc=20")
        self.assertEqual(r, {"id": 1, "position": 1000, "speed": 500, "acc": 20})
        self.assertEqual(goal(self.vbus, 1), 1000)
        r = await self.json("/st/all?1=100&3=300&speed=200")
        self.assertEqual((r["moved"], r["positions"]), ([1, 3], [100, 300]))
        self.assertEqual((goal(self.vbus, 1), goal(self.vbus, 3)), (100, 300))
        self.assertEqual(await self.json("/st/2/torque/0"), {"id": 2, "torque": False})
        self.assertEqual(await self.json("/st/torque/1"), {"ids": [1, 2, 3], "torque": True})
        self.assertEqual(await self.json("/st/3/setid/9"), {"ids": [1, 2, 9]})
        self.assertEqual(await self.json("/st"), {"ids": [1, 2, 9]})

    async def test_accepted_integers(self):
        await self.ready()
        self.assertEqual((await self.json("/st/+1/ping"))["id"], 1)
        r = await self.json("/st/001/pos/0010?speed=%2B7&acc=000")
        self.assertEqual(r, {"id": 1, "position": 10, "speed": 7, "acc": 0})
        self.assertEqual(await self.json("/st/scan?from=%2B2&to=003&other=x"), {"ids": [2, 3]})
        self.assertEqual(await self.json("/st?junk=1"), {"ids": [2, 3]})

    async def test_rejections_send_nothing(self):
        await self.ready()
        sent = len(self.vbus.received)
        for path, status, error in (
            ("/st/0", 400, ST_ID_ERROR),
            ("/st/254/ping", 400, ST_ID_ERROR),
            ("/st/x/ping", 400, ST_ID_ERROR),
            ("/st/-1", 400, ST_ID_ERROR),
            ("/st/-0/ping", 400, ST_ID_ERROR),
            ("/st/1.0/ping", 400, ST_ID_ERROR),
            ("/st/%s/ping" % ("9" * 1500), 400, ST_ID_ERROR),
            ("/st/1/pos/-0", 400, ST_POSITION_ERROR),
            ("/st/1/pos/10?acc=256", 400, None),
            ("/st/1/pos/10?speed=", 400, None),
            ("/st/1/pos/4096", 400, ST_POSITION_ERROR),
            ("/st/1/pos/1.5", 400, ST_POSITION_ERROR),
            ("/st/1/pos/", 404, None),
            ("/st/1/pos/10?speed=5000", 400, None),
            ("/st/1/pos/10?speed=1&speed=2", 400, "Parameter 'speed' given more than once"),
            ("/st/all?1=100&1=200", 400, "Parameter '1' given more than once"),
            ("/st/all?1=5000", 400, ST_POSITION_ERROR),
            ("/st/all?7=100", 409, None),   # not discovered
            ("/st/all", 400, None),
            ("/st/1/torque/2", 400, None),
            ("/st/torque/yes", 400, None),
            ("/st/1/setid/0", 400, None),
            ("/st/1/setid/1", 400, None),
            ("/st/scan?from=0", 400, ST_ID_ERROR),
            ("/st/scan?from=9&to=3", 400, None),
        ):
            body = await self.json(path, status)
            self.assertTrue(isinstance(body["error"], str))
            if error:
                self.assertEqual(body["error"], error, path)
        self.assertEqual(len(self.vbus.received), sent)
        self.assertEqual(self.app.state.st_ids, [1, 2, 3])
        r = await self.client.post("/st/1/pos/10")
        self.assertEqual(r.status_code, 405)

    async def test_no_reply_504_bad_reply_502(self):
        await self.ready()
        body = await self.json("/st/7/ping", 504)
        self.assertEqual(body, {"error": "ST3215 id 7: no reply"})
        body = await self.json("/st/7", 504)
        self.assertTrue("7" in body["error"])
        self.vbus.fault_rate = 1.0  # every reply dropped or corrupted on the wire
        seen = set()
        for sid in (1, 2, 3, 1, 2, 3):
            r = await self.client.get("/st/%d" % sid)
            seen.add(r.status_code)
            self.assertTrue(r.json["error"].startswith("ST3215 id %d: " % sid), r.json)
            if r.status_code == 502:
                self.assertTrue("bad reply" in r.json["error"], r.json)
        self.assertTrue(502 in seen and seen <= {502, 504}, seen)
        self.vbus.fault_rate = 0.0
        self.app.commands.st.bus.close()  # the wire is gone: a bus error
        self.assertEqual((await self.json("/st/1/ping", 502))["error"][:15], "ST3215 bus erro")

    async def test_no_bus_is_409(self):
        await self.ready(bus=False)
        self.assertEqual(await self.json("/st"), {"ids": []})
        self.assertEqual(await self.json("/st/1/ping", 409), {"error": "ST3215 bus is not available"})
        self.assertEqual((await self.json("/st/scan", 409))["error"], "ST3215 bus is not available")
