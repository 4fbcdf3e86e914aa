# The st_* commands on the simulated board's virtual servos: validation (one
# table for every front end), results, device state and the app wiring.
import asyncio

from esp32motor.commands import st as CS
from esp32motor.errors import CommandError
from esp32motor.wiring import init_st
from helpers import AsyncTestCase, make_app


class StCommandsTest(AsyncTestCase):
    # Set up inside each test: the VM's unittest has no asyncSetUp.
    async def ready(self):
        self.app = make_app()
        self.cmd = self.app.commands
        self.st = self.app.state
        self.topics = []
        self.st.subscribe(self.topics.append)
        init_st(self.app)  # the app's wiring: driver, boot scan, telemetry
        self.vbus = self.app.board.stbus
        for _ in range(200):
            if self.st.st_ids:
                break
            await asyncio.sleep(0)

    def tearDown(self):
        if getattr(self, "app", None):
            self.app.shutdown("test")

    def sent(self):
        # What went on the bus apart from the telemetry task's SYNC_READs.
        return [pk for pk in self.vbus.received if pk[4] != 0x82]

    async def rejected(self, status, message, coro):
        before = len(self.sent())
        try:
            await coro
        except CommandError as e:
            self.assertEqual((e.status, e.message), (status, message))
            self.assertEqual(len(self.sent()), before)  # nothing went on the bus
            return
        self.fail("accepted: " + message)

    async def test_wiring_boot_scan_and_telemetry(self):
        await self.ready()
        self.assertEqual(self.st.st_impl, "python")
        self.assertTrue("st3215: Python bus" in self.app.logs, self.app.logs)
        self.assertEqual(self.st.st_ids, [1, 2, 3])
        self.assertEqual(self.cmd.st_ids(), [1, 2, 3])
        self.assertTrue("st_ids" in self.topics)
        for _ in range(50):
            if len(self.st.st_telemetry) == 3:
                break
            await asyncio.sleep(0)
        self.assertEqual(sorted(self.st.st_telemetry), [1, 2, 3])
        self.assertEqual(self.st.st_telemetry[2]["position"], 2048)
        self.assertTrue("timeouts" in self.st.st_errors)
        snap = self.cmd.snapshot() if hasattr(self.cmd, "snapshot") else None
        if snap is not None:
            self.assertEqual(snap["st"]["bus"], "python")

    async def test_validation_table(self):
        await self.ready()
        id_err = "ST3215 id must be between 1 and 253"
        pos_err = "Position must be between 0 and 4095"
        for bad in (0, 254, 255, -1, "0", "254", "-1", "1.0", "", " 1", "0x01", True, None, 1.0):
            await self.rejected(400, id_err, self.cmd.st_move(bad, 100))
            await self.rejected(400, id_err, self.cmd.st_ping(bad))
            await self.rejected(400, id_err, self.cmd.st_state(bad))
        for bad in (-1, 4096, "4096", "-0", "1e3", "", 2048.0, None, False):
            await self.rejected(400, pos_err, self.cmd.st_move(1, bad))
            await self.rejected(400, pos_err, self.cmd.st_move_discovered(bad))
            await self.rejected(400, pos_err, self.cmd.st_move_all({1: bad}))
        for bad in (-1, 4096, "x", "4096", 1.5):
            await self.rejected(400, "Speed must be between 0 and 4095", self.cmd.st_move(1, 100, speed=bad))
        for bad in (-1, 255, "255", "a"):
            await self.rejected(400, "Acceleration must be between 0 and 254", self.cmd.st_move(1, 100, acc=bad))
            await self.rejected(400, "Acceleration must be between 0 and 254", self.cmd.st_move_discovered(100, 100, bad))
        for bad in (2, -1, "on", "2", None):
            await self.rejected(400, "Torque must be 0 or 1", self.cmd.st_torque(1, bad))
        await self.rejected(400, "New ST3215 id must be between 1 and 253", self.cmd.st_setid(1, 254))
        await self.rejected(400, "New ST3215 id must be between 1 and 253", self.cmd.st_setid(1, "0"))
        await self.rejected(400, "New ST3215 id must differ from the current one", self.cmd.st_setid(2, "2"))
        await self.rejected(400, id_err, self.cmd.st_scan(0, 20))
        await self.rejected(400, id_err, self.cmd.st_scan(1, 254))
        await self.rejected(400, "Scan range must run from the lower id to the higher", self.cmd.st_scan(9, 3))
        await self.rejected(400, "Give at least one <id>=<position>", self.cmd.st_move_all({}))
        await self.rejected(400, "ST3215 id 1 given twice", self.cmd.st_move_all({"1": 5, "01": 6}))
        await self.rejected(409, "ST3215 id 9 is not discovered (scan first)", self.cmd.st_move_all({1: 5, 9: 6}))
        await self.rejected(400, "Mode must be servo (0) or wheel (1)", self.cmd.st_mode(1, "pwm"))

    async def test_text_and_int_values(self):
        await self.ready()
        r = await self.cmd.st_move("+2", "007", speed="4095", acc="254")
        self.assertEqual(r, {"id": 2, "position": 7, "speed": 4095, "acc": 254})
        r = await self.cmd.st_move(3, 4095)
        self.assertEqual(r, {"id": 3, "position": 4095, "speed": CS.ST_SPEED_DEFAULT, "acc": CS.ST_ACC_DEFAULT})
        s = self.vbus.servo(3)
        self.assertEqual((s.t[41], s.t[42] | s.t[43] << 8, s.t[46] | s.t[47] << 8), (50, 4095, 1000))

    async def test_ping_and_absent_servo(self):
        await self.ready()
        self.assertEqual(await self.cmd.st_ping("1"), {"id": 1, "ok": True, "error": 0})
        try:
            await self.cmd.st_ping(9)
            self.fail("absent servo answered")
        except CommandError as e:
            self.assertEqual((e.status, e.message), (504, "ST3215 id 9: no reply"))

    async def test_state_sets_the_frame_and_notifies(self):
        await self.ready()
        d = await self.cmd.st_state(2)
        for k in ("position", "speed", "load", "voltage", "temperature", "moving", "current", "error"):
            self.assertTrue(k in d, k)
        self.assertEqual(d["id"], 2)
        self.assertEqual(self.st.st_state, (2, 0, 2048, d["load"], d["voltage"], d["temperature"]))
        self.assertTrue("st_state" in self.topics)
        try:
            await self.cmd.st_state(9)
        except CommandError as e:
            self.assertEqual(e.status, 504)
        self.assertEqual(self.st.st_state, (9, 0xFF, 0, 0, 0, 0))

    async def test_move_all_and_discovered_are_one_sync_write(self):
        await self.ready()
        before = len(self.sent())
        r = await self.cmd.st_move_all({"3": "3000", 1: 1000}, speed="500", acc=20)
        self.assertEqual(r["moved"], [1, 3])
        self.assertEqual(len(self.sent()), before + 1)
        self.assertEqual(self.sent()[-1][4], 0x83)
        r = await self.cmd.st_move_discovered(1234, 800, 10)
        self.assertEqual(r["moved"], [1, 2, 3])
        self.assertEqual(len(self.sent()), before + 2)
        for sid in (1, 2, 3):
            s = self.vbus.servo(sid)
            self.assertEqual(s.t[42] | s.t[43] << 8, 1234)

    async def test_torque(self):
        await self.ready()
        self.assertEqual(await self.cmd.st_torque("2", "1"), {"id": 2, "torque": True})
        self.assertTrue(self.vbus.servo(2).torque())
        self.assertEqual(await self.cmd.st_torque(None, False), {"ids": [1, 2, 3], "torque": False})
        self.assertFalse(self.vbus.servo(2).torque())

    async def test_setid_then_rescan(self):
        await self.ready()
        self.topics[:] = []
        self.assertEqual(await self.cmd.st_setid(1, 5), [2, 3, 5])
        self.assertEqual(self.st.st_ids, [2, 3, 5])
        self.assertTrue("st_ids" in self.topics)
        self.assertEqual(await self.cmd.st_setid("5", "200"), [2, 3, 200])  # outside 1..20
        try:
            await self.cmd.st_setid(2, 3)
            self.fail("took an id in use")
        except CommandError as e:
            self.assertEqual((e.status, e.message), (409, "ST3215 id 3 is already in use"))

    async def test_scan_range_and_list(self):
        await self.ready()
        self.assertEqual(await self.cmd.st_scan("2", "3"), [2, 3])
        self.assertEqual(self.st.st_ids, [2, 3])
        self.assertEqual(await self.cmd.st_list(), [1, 2, 3])

    async def test_mode_and_calibrate(self):
        await self.ready()
        self.assertEqual(await self.cmd.st_mode(1, "wheel"), {"id": 1, "mode": "wheel"})
        self.assertEqual(self.vbus.servo(1).mode(), 1)
        self.assertEqual(await self.cmd.st_mode(1, "0"), {"id": 1, "mode": "servo"})
        self.assertEqual(await self.cmd.st_calibrate(2), {"id": 2, "position": 2048})

    async def test_no_servos_discovered(self):
        await self.ready()
        self.st.st_ids = []
        await self.rejected(409, "No ST3215 servos discovered (scan first)", self.cmd.st_move_discovered(100))
        await self.rejected(409, "No ST3215 servos discovered (scan first)", self.cmd.st_torque(None, 1))


class NoBusTest(AsyncTestCase):
    async def test_commands_refuse_without_a_bus(self):
        app = make_app()
        try:
            await app.commands.st_ping(1)
            self.fail("no bus, yet it answered")
        except CommandError as e:
            self.assertEqual((e.status, e.message), (409, "ST3215 bus is not available"))
        self.assertEqual(app.commands.st_ids(), [])


class StWheelTest(AsyncTestCase):
    async def test_wheel_mode_guards_positions_and_spins(self):
        app = make_app()
        init_st(app)
        cmd, st = app.commands, app.state
        try:
            for _ in range(200):
                if st.st_ids:
                    break
                await asyncio.sleep(0)
            try:
                await cmd.st_wheel(1, 500)
                self.fail("spun a servo in servo mode")
            except CommandError as e:
                self.assertEqual((e.status, e.message), (409, "ST3215 id 1 is in servo mode: set wheel mode first"))
            await cmd.st_mode(1, "wheel")
            self.assertEqual(await cmd.st_wheel("1", "-1200", acc=0), {"id": 1, "speed": -1200, "acc": 0})
            servo = app.board.stbus.servo(1)
            app.board.clock.now += 500
            self.assertEqual((await cmd.st_state(1))["speed"], -1200)
            for bad in ("4096", -4096, "1.5", None):
                try:
                    await cmd.st_wheel(1, bad)
                    self.fail("accepted %r" % (bad,))
                except CommandError as e:
                    self.assertEqual(e.message, "Wheel speed must be between -4095 and 4095")
            moves = lambda: [pk for pk in app.board.stbus.received if pk[4] != 0x82]
            before = len(moves())
            for coro in (cmd.st_move(1, 100), cmd.st_move_all({1: 100}), cmd.st_move_discovered(100)):
                try:
                    await coro
                    self.fail("a position in wheel mode")
                except CommandError as e:
                    self.assertEqual((e.status, e.message),
                                     (409, "ST3215 id 1 is in wheel mode: use st_wheel or set servo mode"))
            self.assertEqual(len(moves()), before)
            await cmd.st_wheel(1, 0)
            await cmd.st_mode(1, "servo")
            self.assertEqual((await cmd.st_move(1, 100))["position"], 100)
            self.assertEqual(servo.mode(), 0)
        finally:
            app.shutdown("test")
