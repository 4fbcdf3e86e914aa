# Telemetry mode on the simulated board's virtual servos: its rate and servos
# set through the one command (console, HTTP and WebSocket call it), stored,
# applied at the next cycle; the states in /state; a command on the bus waits
# at most one telemetry transaction.
import asyncio
import json

from microdot.test_client import TestClient

from esp32motor import http
from esp32motor.console.table import execute
from esp32motor.http import ws
from esp32motor.errors import CommandError
from esp32motor.wiring import init_st
from simulator.board import yield_now
from helpers import AsyncTestCase, make_app

_SYNC_READ = 0x82


class TelemetryTest(AsyncTestCase):
    async def ready(self, servos=(1, 2, 3)):
        self.app = make_app(servos=servos)
        self.cmd = self.app.commands
        self.st = self.app.state
        init_st(self.app)
        self.vbus = self.app.board.stbus
        for _ in range(400):
            if self.st.st_ids and self.st.st_telemetry:
                break
            await asyncio.sleep(0)

    def tearDown(self):
        if getattr(self, "app", None):
            self.app.shutdown("test")

    def sync_reads(self):
        # the ids of every SYNC_READ sent so far
        return [list(pk[7:-1]) for pk in self.vbus.received if pk[4] == _SYNC_READ]

    async def cycles(self, n):
        # let the telemetry task run n more cycles
        want = len(self.sync_reads()) + n
        for _ in range(2000):
            if len(self.sync_reads()) >= want:
                return
            await yield_now()
        self.fail("telemetry stalled")

    def refused(self, status, message, *args):
        try:
            self.cmd.st_telemetry(*args)
        except CommandError as e:
            self.assertEqual((e.status, e.message), (status, message))
            return
        self.fail("accepted %r" % (args,))

    async def test_rate_and_ids_are_stored_and_applied(self):
        await self.ready()
        r = self.cmd.st_telemetry()
        self.assertEqual((r["ms"], r["ids"]), (250, [1, 2, 3]))  # the defaults
        self.assertEqual(r["max_hz"], 1000000 // (10 * (7 + 3 * 22)))
        r = self.cmd.st_telemetry(200, "3,1")
        self.assertEqual((r["ms"], r["ids"]), (5, [3, 1]))
        self.assertEqual(self.app.settings.get("st_telemetry_ms"), 5)
        self.assertEqual(self.app.settings.get("st_telemetry_ids"), "3,1")
        await self.cycles(2)
        self.assertEqual(self.sync_reads()[-1], [3, 1])
        self.assertEqual(sorted(self.st.st_telemetry), [1, 3])
        self.assertEqual(self.cmd.snapshot()["st"]["poll"]["ids"], [3, 1])
        r = self.cmd.st_telemetry(300)  # a ceiling: 4 ms is 250 Hz, 3 ms would exceed it
        self.assertEqual(r["ms"], 4)
        self.assertEqual(self.cmd.st_telemetry(None, "all")["ids"], [1, 2, 3])
        self.assertEqual(self.cmd.st_telemetry(ms=20)["ms"], 20)
        self.assertEqual(self.cmd.st_telemetry(0)["ms"], 0)
        n = len(self.sync_reads())
        for _ in range(50):
            await asyncio.sleep(0)
        self.assertEqual(len(self.sync_reads()), n)  # off

    async def test_bad_input_changes_nothing(self):
        await self.ready()
        before = dict(self.app.settings.public())
        self.refused(400, "Telemetry rate (hz) must be between 0 and 1000", 1001)
        self.refused(400, "Telemetry rate (hz) must be between 0 and 1000", "fast")
        self.refused(400, "Telemetry rate (hz) must be between 0 and 1000", "1.5")
        self.refused(400, "Give hz or ms, not both", 10, None, 100)
        self.refused(400, "Telemetry period (ms) must be between 0 and 60000", None, None, 60001)
        bad_ids = "ids must be ST3215 ids 1-253 separated by commas, each once, or all"
        self.refused(400, bad_ids, 10, "1,1")
        self.refused(400, bad_ids, 10, "1;2")
        self.refused(400, "ST3215 id 2 given twice", 10, [2, 2])
        self.refused(400, "ST3215 id must be between 1 and 253", 10, [0])
        self.refused(409, "ST3215 id 9 is not discovered (scan first)", 10, "1,9")
        self.assertEqual(self.app.settings.public(), before)

    async def test_a_command_waits_at_most_one_telemetry_transaction(self):
        # 20 servos: two SYNC_READ transactions per cycle, back to back (1 ms).
        await self.ready(servos=tuple(range(1, 21)))
        self.cmd.settings.update({"st_telemetry_ms": 1})
        await self.cycles(3)
        for k in range(6):
            at = len(self.vbus.received)
            r = await self.cmd.st_move(k % 20 + 1, 1000 + k)
            self.assertEqual(r["position"], 1000 + k)
            moved = [i for i, pk in enumerate(self.vbus.received) if i >= at and pk[4] == 0x03]
            between = [pk for pk in self.vbus.received[at:moved[0]] if pk[4] == _SYNC_READ]
            self.assertTrue(len(between) <= 1, between)
            await asyncio.sleep(0)
        self.assertTrue([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16] in self.sync_reads())
        self.assertTrue([17, 18, 19, 20] in self.sync_reads())

    async def test_console_http_and_websocket_set_it(self):
        await self.ready()
        out = await execute(self.app, b"st telemetry 100 ids 2")
        self.assertEqual(out, ["st: telemetry every 10 ms (%d Hz now, the wire allows %d) for ids 2" % (
            self.st.st_hz, 1000000 // (10 * 29))])
        self.assertEqual(self.app.settings.get("st_telemetry_ids"), "2")
        self.assertEqual(self.app.logs[-1], "st: telemetry every 10 ms for 2")
        self.assertEqual(await execute(self.app, b"st telemetry off"), ["st: telemetry off"])
        self.assertEqual(self.app.logs[-1], "st: telemetry off")  # not "every 0 ms"
        out = await execute(self.app, b"st telemetry 10 ids")
        self.assertTrue(out[0].startswith("error: usage: st telemetry"), out)
        self.assertEqual(self.app.settings.get("st_telemetry_ms"), 0)
        out = await execute(self.app, b"st telemetry ids all")
        self.assertEqual(out, ["st: telemetry off"])
        self.assertEqual(self.app.settings.get("st_telemetry_ids"), "")
        client = TestClient(http.create_app(self.app))
        r = await client.get("/st/telemetry?hz=50&ids=1,3")
        self.assertEqual(r.status_code, 200, r.text)
        self.assertEqual((r.json["ms"], r.json["ids"]), (20, [1, 3]))
        r = await client.get("/st/telemetry?hz=50&ms=3")
        self.assertEqual((r.status_code, r.json), (400, {"error": "Give hz or ms, not both"}))
        r = await client.get("/st/telemetry")
        self.assertEqual(r.json["ids"], [1, 3])
        sent = []

        async def send(obj):
            sent.append(json.loads(json.dumps(obj)))

        c = ws.Client(ws.Hub(self.app), send)
        r = await c.handle('{"cmd": "st_telemetry", "hz": 250, "ids": [2, 3], "id": 4}')
        self.assertEqual((r["type"], r["id"], r["result"]["ms"], r["result"]["ids"]), ("reply", 4, 4, [2, 3]))
        r = await c.handle('{"cmd": "st_telemetry", "hz": true}')
        self.assertEqual((r["type"], r["status"]), ("error", 400))
        await self.cycles(2)
        self.assertEqual(sorted(self.cmd.snapshot()["st"]["telemetry"]), ["2", "3"])

    async def test_achieved_rate_is_reported_and_never_above_the_request(self):
        self.app = make_app(manual=False)  # real time: the rate is cycles per real second
        self.cmd = self.app.commands
        init_st(self.app)
        self.vbus = self.app.board.stbus
        for _ in range(500):
            await asyncio.sleep(0.001)
            if self.app.state.st_ids:
                break
        self.cmd.st_telemetry(50)
        for _ in range(300):
            await asyncio.sleep(0.01)
            if self.cmd.st_poll()["hz"]:
                break
        self.assertTrue(0 < self.cmd.st_poll()["hz"] <= 50, self.cmd.st_poll())
