# The console's `st` commands against virtual ST3215 servos on the simulated
# bus: exact answers, and errors that leave every servo as it was.
from esp32motor.console.table import execute
from esp32motor.st3215.driver import Driver
from helpers import AsyncTestCase, make_app

_GOAL = 42  # goal position register

ALL = "st all <id>=<pos> ... [speed <s>] [acc <a>]"
POS = "st <id> pos <v> [speed <s>] [acc <a>]"
ST = "st list | st scan [<from> <to>] | st all <id>=<pos> ... | st torque <0|1> | st <id> pos|torque|setid|ping|state ..."


class StConsoleTest(AsyncTestCase):
    def setUp(self):
        self.app = make_app()
        bus, impl = self.app.board.st_bus(self.app.cfg)
        self.app.commands.st = Driver(bus, self.app.log)
        self.app.state.st_impl = impl
        self.vbus = self.app.board.stbus

    async def say(self, line):
        return await execute(self.app, line.encode())

    def servos(self):
        return [(s.id, s._get16(_GOAL), s.torque()) for s in sorted(self.vbus.servos.values(), key=lambda s: s.id)]

    async def rejected(self, line, answer):
        before = (self.servos(), list(self.app.state.st_ids), len(self.vbus.received))
        self.assertEqual(await self.say(line), [answer], line)
        self.assertEqual((self.servos(), list(self.app.state.st_ids), len(self.vbus.received)), before, line)

    async def test_list_and_scan(self):
        self.assertEqual(await self.say("st list"), ["st: ids 1 2 3"])
        self.assertEqual(await self.say("st scan 1 2"), ["st: ids 1 2"])
        self.assertEqual(self.app.state.st_ids, [1, 2])
        self.assertEqual(await self.say("st scan +2 003"), ["st: ids 2 3"])
        self.assertEqual(await self.say("st scan 10 20"), ["st: ids none"])
        self.assertEqual(await self.say("st scan"), ["st: ids 1 2 3"])
        u = " (usage: st scan [<from> <to>])"
        await self.rejected("st scan 5", "error: give both <from> and <to>" + u)
        await self.rejected("st scan 1 2 3", "error: too many arguments" + u)
        await self.rejected("st scan 5 1", "error: Scan range must run from the lower id to the higher" + u)
        for bad in ("0 5", "1 254", "1.5 3", "--1 3", "-0 3", "a b"):
            await self.rejected("st scan " + bad, "error: ST3215 id must be between 1 and 253" + u)
        await self.rejected("st list 1", "error: too many arguments (usage: st list)")

    async def test_ping(self):
        await self.say("st list")
        self.assertEqual(await self.say("st 1 ping"), ["st 1: ok"])
        self.assertEqual(await self.say("st +2 ping"), ["st 2: ok"])
        self.assertEqual(await self.say("st 003 ping"), ["st 3: ok"])
        self.assertEqual(await self.say("st 9 ping"), ["error: ST3215 id 9: no reply"])
        self.vbus.servo(1).error = 0x20  # overload bit in the status packet
        self.assertEqual(await self.say("st 1 ping"), ["st 1: ok (status error 0x20)"])
        u = " (usage: st <id> ping)"
        for bad in ("0", "254", "1.5", "--5", "-0", "x"):
            await self.rejected("st %s ping" % bad, "error: ST3215 id must be between 1 and 253" + u)
        await self.rejected("st 1 ping 2", "error: too many arguments" + u)

    async def test_move_one(self):
        await self.say("st list")
        self.assertEqual(await self.say("st 1 pos 1000"), ["st 1: moving to 1000 (speed 1000, acc 50)"])
        self.assertEqual(await self.say("st 2 pos +4095 speed 007 acc 254"), ["st 2: moving to 4095 (speed 7, acc 254)"])
        self.assertEqual(await self.say("st 3 pos 0 acc 0 speed 0"), ["st 3: moving to 0 (speed 0, acc 0)"])
        self.assertEqual(self.servos(), [(1, 1000, True), (2, 4095, True), (3, 0, True)])
        u = " (usage: %s)" % POS
        await self.rejected("st 1 pos 4096", "error: Position must be between 0 and 4095" + u)
        await self.rejected("st 1 pos -0", "error: Position must be between 0 and 4095" + u)
        await self.rejected("st 1 pos 1.5", "error: Position must be between 0 and 4095" + u)
        await self.rejected("st 1 pos 100 speed 4096", "error: Speed must be between 0 and 4095" + u)
        await self.rejected("st 1 pos 100 acc 255", "error: Acceleration must be between 0 and 254" + u)
        await self.rejected("st 1 pos", "error: missing argument" + u)
        await self.rejected("st 1 pos 100 speed", "error: missing value after speed" + u)
        await self.rejected("st 1 pos 100 fast 5", "error: unexpected 'fast'" + u)
        await self.rejected("st 1 pos 100 speed 1 speed 2", "error: speed given twice" + u)
        await self.rejected("st 300 pos 100", "error: ST3215 id must be between 1 and 253" + u)
        self.assertEqual(await self.say("st 9 pos 100"), ["error: ST3215 id 9: no reply"])  # a fault: no usage

    async def test_move_all(self):
        await self.say("st list")
        self.assertEqual(await self.say("st all 1=100 3=300 speed 500 acc 10"),
                         ["st: moving 1=100 3=300 (speed 500, acc 10)"])
        self.assertEqual(await self.say("st all 002=+200"), ["st: moving 2=200 (speed 1000, acc 50)"])
        self.assertEqual(self.servos(), [(1, 100, True), (2, 200, True), (3, 300, True)])
        u = " (usage: %s)" % ALL
        await self.rejected("st all 1=500 9=500", "error: ST3215 id 9 is not discovered (scan first)")
        await self.rejected("st all 1=500 2=4096", "error: Position must be between 0 and 4095" + u)
        await self.rejected("st all 1=5 01=6", "error: ST3215 id 1 given twice" + u)
        await self.rejected("st all 1=5 1=6", "error: ST3215 id 1 given twice" + u)
        await self.rejected("st all 1=5 x=6", "error: ST3215 id must be between 1 and 253" + u)
        await self.rejected("st all 1=", "error: Position must be between 0 and 4095" + u)
        await self.rejected("st all", "error: give at least one <id>=<pos>" + u)
        await self.rejected("st all speed 5 1=100", "error: give at least one <id>=<pos>" + u)
        await self.rejected("st all 1=100 speed", "error: missing value after speed" + u)
        await self.rejected("st all 1=100 speed 5 2=7", "error: unexpected '2=7'" + u)
        await self.rejected("st all 1=100 acc 1.5", "error: Acceleration must be between 0 and 254" + u)

    async def test_torque(self):
        await self.say("st list")
        self.assertEqual(await self.say("st torque 0"), ["st: torque off for ids 1 2 3"])
        self.assertEqual([t for _, _, t in self.servos()], [False] * 3)
        self.assertEqual(await self.say("st 2 torque 1"), ["st 2: torque on"])
        self.assertEqual(await self.say("st torque +1"), ["st: torque on for ids 1 2 3"])
        self.assertEqual(await self.say("st 2 torque 00"), ["st 2: torque off"])
        await self.rejected("st torque 2", "error: Torque must be 0 or 1 (usage: st torque <0|1>)")
        await self.rejected("st torque", "error: missing argument (usage: st torque <0|1>)")
        await self.rejected("st torque 1 2", "error: too many arguments (usage: st torque <0|1>)")
        await self.rejected("st 2 torque on", "error: Torque must be 0 or 1 (usage: st <id> torque <0|1>)")
        await self.rejected("st 2 torque", "error: missing argument (usage: st <id> torque <0|1>)")

    async def test_torque_all_needs_a_scan(self):
        await self.say("st scan 10 20")
        await self.rejected("st torque 1", "error: No ST3215 servos discovered (scan first)")

    async def test_setid_then_rescan(self):
        await self.say("st list")
        self.assertEqual(await self.say("st 1 setid 7"), ["st 1: id is now 7; ids 2 3 7"])
        self.assertEqual(self.app.state.st_ids, [2, 3, 7])
        self.assertEqual(await self.say("st 7 ping"), ["st 7: ok"])
        u = " (usage: st <id> setid <new>)"
        await self.rejected("st 7 setid 7", "error: New ST3215 id must differ from the current one" + u)
        await self.rejected("st 7 setid 0", "error: New ST3215 id must be between 1 and 253" + u)
        await self.rejected("st 7 setid", "error: missing argument" + u)

    async def test_state(self):
        await self.say("st list")
        await self.say("st 1 pos 1000")
        (line,) = await self.say("st 1 state")
        self.assertTrue(line.startswith("st 1: position "), line)
        for part in ("speed ", "load ", "voltage ", " V, temperature 26 C", "moving ", "current ", "error 0x00"):
            self.assertTrue(part in line, line)
        self.assertEqual(self.app.state.st_state[0:2], (1, 0))
        self.assertEqual(await self.say("st 9 state"), ["error: ST3215 id 9: no reply"])
        self.assertEqual(self.app.state.st_state[0:2], (9, 0xFF))
        await self.rejected("st 1 state now", "error: too many arguments (usage: st <id> state)")

    async def test_unknown_st_commands(self):
        await self.rejected("st", "error: missing st command (usage: %s)" % ST)
        await self.rejected("st foo", "error: unknown st command 'foo' (usage: %s)" % ST)
        await self.rejected("st 1", "error: st 1 needs what to do: pos <v>, torque <0|1>, setid <new>, ping or state"
                                    " (usage: %s)" % ST)
        await self.rejected("st 1 fly 2", "error: unknown st command '1 fly' (usage: %s)" % ST)

    async def test_status_names_the_bus(self):
        await self.say("st list")
        self.assertTrue("  st3215: ids 1 2 3, bus Python" in await self.say("status"))
