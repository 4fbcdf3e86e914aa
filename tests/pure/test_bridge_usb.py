# `bridge usb` on the simulated board: the console's stream carries servo bytes
# (the Python twin forwards them to the virtual bus) until the BOOT button, a
# held break or the end of input; meanwhile motors are stopped, servo commands
# are refused with a clear error, and /state and the motor timeout keep working.
import asyncio

from esp32motor import console
from esp32motor.errors import CommandError
from esp32motor.st3215.driver import Driver
from simulator.board import SimUart0
from helpers import AsyncTestCase, make_app, spin
from simulator.stbus_model import packet

PING1 = packet(1, 0x01)
ACK1 = packet(1, 0x00)


class BridgeUsbTest(AsyncTestCase):
    def setUp(self):
        self.app = app = make_app()
        bus, impl = app.board.st_bus(app.cfg)
        app.st_bus = bus
        app.commands.st = Driver(bus, app.log)
        app.state.st_impl = impl
        self.uart = SimUart0(interactive=False)
        app.board.console_io = self.uart
        self.task = None

    async def asyncTearDown(self):
        if self.task is not None:
            self.task.cancel()
            await spin(2)

    def tearDown(self):  # the VM runner has no asyncTearDown
        if self.task is not None:
            self.task.cancel()

    async def enter(self, line=b"bridge usb\n"):
        self.task = asyncio.create_task(console.run(self.app))
        self.uart.feed(line)
        await spin(10)
        return self.uart.take()

    async def wait_out(self, n=1, rounds=200):
        for _ in range(rounds):
            if len(self.uart.out) >= n:
                break
            await spin(1)
        return bytes(self.uart.out)

    async def press_boot(self):
        # The BOOT button held until the bridge has ended (or 100 rounds), then let go.
        board = self.app.board
        board.boot_held = True
        for _ in range(100):
            await spin(1)
            if self.app.state.bridge is None:
                break
        board.boot_held = False
        await spin(5)

    async def test_enter_forward_and_leave_with_boot(self):
        app = self.app
        app.commands.set_motors({"a": 60, "b": -40})
        out = await self.enter(b"ma 60\nbridge usb\n")
        self.assertEqual(out, "motor a: 60\nbridge: servo bus on USB at 1000000 baud, motors stopped; the console "
                              "is gone until a reset, the BOOT button or a held break\n")
        self.assertEqual(app.state.motors, [0, 0, 0, 0])
        self.assertEqual(app.board.bank.reading(0), (0, 0, 0))
        self.assertEqual(app.state.last_stop, "bridge usb")
        self.assertEqual(app.state.bridge, "usb")
        # servo bytes both ways, untouched; typed commands are bus bytes now
        self.uart.feed(PING1)
        self.assertEqual(await self.wait_out(6), ACK1)
        self.uart.out = bytearray()
        self.uart.feed(b"help\n")
        await spin(20)
        self.assertEqual(bytes(self.uart.out), b"")
        app.log("a log line while bridged")
        self.assertEqual(bytes(self.uart.out), b"")
        # the BOOT button ends it; the console answers again
        await self.press_boot()
        out = self.uart.take()
        self.assertTrue(out.startswith("bridge: ended (BOOT button) after 11 bytes to the bus, 6 back"), out)
        self.assertIn("a log line while bridged", app.logs)
        self.uart.feed(b"st 1 ping\n")
        self.assertEqual((await self.wait_out(5)).decode(), "st 1: ok\n")

    async def test_a_bridge_ends_even_when_no_part_can_load(self):
        # Ending a bridge hands the servo bus back (the firmware's servo tasks
        # and commands resume), so it loads nothing that could fail: a board
        # short of heap (MemoryError) would keep the bus bridged and its lock
        # taken until a reset. Here commands/bridge.py cannot load when the
        # BOOT button ends the bridge (its import fails halfway).
        import sys

        from esp32motor import commands

        app = self.app
        out = await self.enter()
        self.assertTrue(out.startswith("bridge: servo bus on USB"), out)
        self.assertFalse("esp32motor.commands.bridge" in sys.modules)  # released after bridge_begin
        saved = commands.number
        del commands.number  # commands/bridge.py imports it
        try:
            await self.press_boot()
        finally:
            commands.number = saved
        self.assertIsNone(app.state.bridge)
        self.assertFalse(app.commands.st.lock.locked())
        self.assertIn("bridge: usb bridge ended (BOOT button); the firmware's servo tasks resume", app.logs)
        self.assertTrue(self.uart.take().startswith("bridge: ended (BOOT button)"))
        self.uart.feed(b"st 1 ping\n")
        self.assertEqual((await self.wait_out(5)).decode(), "st 1: ok\n")  # the bus serves again

    async def test_servo_commands_refused_state_and_timeout_keep_working(self):
        app = self.app
        c = app.commands
        await self.enter()
        for call in (lambda: c.st_ping(1), lambda: c.st_move(1, 100), lambda: c.st_scan(),
                     lambda: c.st_torque(None, 1), lambda: c.st_state(2)):
            with self.assertRaises(CommandError) as e:
                await call()
            self.assertEqual(e.exception.status, 409)
            self.assertEqual(e.exception.message,
                             "ST3215 bus is bridged to USB: the bus belongs to the PC until the bridge ends")
        snap = c.snapshot()
        self.assertEqual(snap["st"]["bridge"], "usb")
        # motors may run again (WiFi/BLE), and the motor timeout still stops them
        app.settings.update({"motor_timeout_ms": 500})
        c.set_motors({"a": 30})
        app.board.clock.now += 600
        app.check()
        self.assertEqual(app.state.motors, [0, 0, 0, 0])
        self.assertEqual(app.state.last_stop, "timeout")
        # the telemetry loop is paused: the bus hears nothing from the firmware
        before = len(app.board.stbus.received)
        await spin(20)
        self.assertEqual(len(app.board.stbus.received), before)

    async def test_a_held_break_ends_it(self):
        await self.enter()
        self.uart.brk = True
        for _ in range(100):
            await spin(1)
            if self.app.state.bridge is None:
                break
        self.uart.brk = False
        await spin(5)
        self.assertTrue(self.uart.take().startswith("bridge: ended (break)"))
        self.assertIsNone(self.app.state.bridge)

    async def test_input_closed_mid_packet(self):
        await self.enter()
        self.uart.feed(PING1[:3])
        self.uart.close()
        for _ in range(100):
            await spin(1)
            if self.app.state.bridge is None:
                break
        self.assertIsNone(self.app.state.bridge)
        await spin(5)
        out = self.uart.take()
        self.assertTrue(out.startswith("bridge: ended (host closed) after 3 bytes"), out)
        self.assertIn("console: input closed, other interfaces keep running", self.app.logs)

    async def test_refusals_leave_everything_as_it_was(self):
        app = self.app
        app.commands.set_motors({"a": 20})
        out = await self.enter(b"bridge tcp\nbridge usb 12345\nbridge\n")
        self.assertEqual(out.split("\n"), [
            "error: unknown bridge 'tcp' (the TCP bridge is the setting bridge_port) (usage: bridge usb [<baud>])",
            "error: Baud rate must be one of: 1000000, 500000, 250000, 115200, 76800, 57600, 38400, 19200, 9600"
            " (usage: bridge usb [<baud>])",
            "error: missing argument (usage: bridge usb [<baud>])",
            "",
        ])
        self.assertEqual(app.state.motors[0], 20)
        self.assertIsNone(app.state.bridge)
        app.commands.st = None
        self.uart.feed(b"bridge usb 115200\n")
        self.assertEqual((await self.wait_out(10)).decode(),
                         "error: ST3215 bus is not available\n")  # a refusal: no usage
        self.assertIsNone(app.state.bridge)

    async def test_a_bridge_that_cannot_load_takes_nothing(self):
        # The bridge's code loads with the first `bridge usb` (a board short
        # of heap: MemoryError; here its import fails halfway): the console
        # says so and nothing was taken: the motors run on, the servo bus is
        # not bridged and its lock is free. The next `bridge usb` bridges.
        import sys

        from esp32motor import compat

        import esp32motor

        app = self.app
        self.assertEqual(await self.enter(b"ma 20\n"), "motor a: 20\n")  # the console's own parts load
        kept = sys.modules.pop("esp32motor.bridge", None)
        if kept is not None:
            self.addCleanup(sys.modules.__setitem__, "esp32motor.bridge", kept)
        if "bridge" in esp32motor.__dict__:
            delattr(esp32motor, "bridge")
        saved = compat.const
        del compat.const  # bridge.py imports it first
        try:
            self.uart.feed(b"bridge usb\n")
            await spin(10)
            out = self.uart.take()
        finally:
            compat.const = saved
        self.assertTrue(out.startswith("error: command failed ("), out)
        self.assertEqual((app.state.motors[0], app.state.bridge), (20, None))
        self.assertFalse(app.commands.st.lock.locked())
        self.assertEqual((await app.commands.st_ping(1))["id"], 1)  # the bus serves
        self.uart.feed(b"bridge usb\n")
        out = (await self.wait_out(10)).decode()
        self.assertTrue(out.startswith("bridge: servo bus on USB at 1000000 baud"), out)
        self.assertEqual((app.state.motors[0], app.state.bridge), (0, "usb"))
