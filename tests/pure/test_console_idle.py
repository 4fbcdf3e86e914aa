# An idle console lets its everyday parts go (the session, the verb table,
# the st verbs) and loads them again with the next byte: what the user sees
# is the same as on a console that never went idle (echo, editing, history,
# masked words, answers, log lines around the prompt).
import asyncio
import sys
import unittest

import esp32motor
from esp32motor import console
from esp32motor.console.session import IDLE_MS
from esp32motor.st3215.driver import Driver
from helpers import AsyncTestCase, make_app, spin
from simulator.board import SimUart0

PARTS = ("session", "table", "st")

# What a user types, in pieces; between pieces the console is left idle (or
# not): a motor, a servo ping, a recalled line edited, a masked password
# (kept out of the history), CR then LF apart, a verb from outside. With
# each piece, whether it leaves something pending (the session stays).
SCRIPT = (
    (b"ma 5\r", False),
    (b"st 1 ping\r", False),
    (b"\x1b[A", True),                   # Up: a recalled line, then edited: ping -> state
    (b"\x7f\x7f\x7f\x7fstate\r", False),
    (b"wifi Home pw123\r", False),
    (b"\x1b[A\x1b[A\r", False),           # the wifi line is not in the history
    (b"mb 7\r", False),
    (b"\nmb 8\r", False),                 # the LF after the CR before is swallowed, idle or not
    (b"outside 1\r", False),
    (b"mc\r", False),
    (b"help outside\r", False),
)


def _outside(app, args):
    return "outside: " + args[0]


class IdleTest(AsyncTestCase):
    def setUp(self):
        console.OUTSIDE.append(("outside; outside; 1 1; <word>", _outside, "a verb from outside the package"))
        self.release()  # a console not yet used (other tests import its parts)

    def tearDown(self):
        del console.OUTSIDE[-1]
        self.release()

    def release(self):
        for p in PARTS:
            esp32motor.release("esp32motor.console." + p)

    async def start(self, interactive=True):
        app = make_app()
        bus, impl = app.board.st_bus(app.cfg)
        app.commands.st = Driver(bus, app.log)
        app.state.st_impl = impl
        app.state.st_ids = [1, 2, 3]
        uart = app.board.console_io = SimUart0(interactive)
        # log lines go to the same stream, as print() does on UART0
        app.log.out = lambda *a: uart.write((" ".join(str(x) for x in a) + "\r\n").encode())
        task = asyncio.create_task(console.run(app))
        await spin(5)
        return app, uart, task

    async def idle(self, app, ms=IDLE_MS):
        # The manual clock on by ms (no byte meanwhile), then a few turns.
        app.board.clock.now += ms
        await spin(5)

    def loaded(self):
        return [p for p in PARTS if "esp32motor.console." + p in sys.modules or p in console.__dict__]

    async def run_script(self, interactive, idle):
        # -> what the console wrote for each piece (the first: before any)
        app, uart, task = await self.start(interactive)
        out = [uart.take()]
        for piece, pending in SCRIPT:
            uart.feed(piece)
            await spin(20)
            if idle:
                await self.idle(app)
                loaded = self.loaded()
                self.assertEqual("session" in loaded, pending, piece)
                if not pending:
                    self.assertEqual(loaded, [], piece)
            app.log("a log line")  # drawn around the prompt, session loaded or not
            out.append(uart.take())
        uart.close()
        await spin(5)
        self.assertTrue(task.done())
        self.assertEqual(uart.take(), "console: input closed, other interfaces keep running\r\n")
        self.assertEqual(self.loaded(), [])  # released when input closes too
        return out

    async def compare(self, interactive):
        busy = await self.run_script(interactive, False)
        self.release()
        self.assertEqual(await self.run_script(interactive, True), busy)
        return busy

    async def test_a_terminal_after_idle_looks_the_same(self):
        out = await self.compare(True)
        self.assertEqual(out[0], "console ready, type help\r\n> ")
        self.assertEqual(out[1], "ma 5\r\nmotor a: 5\r\n> \r\x1b[Ka log line\r\n> ")
        self.assertEqual(out[3], "\r\x1b[K> st 1 ping\r\x1b[Ka log line\r\n> st 1 ping")
        self.assertTrue(out[4].startswith("\x08 \x08" * 4 + "state\r\nst 1: position "), out[4])
        self.assertTrue(out[5].startswith("wifi Home *****\r\nwifi: credentials saved for 'Home'"), out[5])
        self.assertEqual(out[6], "\r\x1b[K> st 1 state\r\x1b[K> st 1 ping\r\nst 1: ok\r\n> \r\x1b[Ka log line\r\n> ")
        self.assertEqual(out[8], "mb 8\r\nmotor b: 8\r\n> \r\x1b[Ka log line\r\n> ")
        self.assertEqual(out[9], "outside 1\r\noutside: 1\r\n> \r\x1b[Ka log line\r\n> ")
        self.assertEqual(out[11], "help outside\r\noutside <word>  a verb from outside the package\r\n> "
                                  "\r\x1b[Ka log line\r\n> ")

    async def test_a_pipe_after_idle_answers_the_same(self):
        out = await self.compare(False)
        self.assertEqual(out[0], "")
        self.assertEqual(out[1], "motor a: 5\na log line\r\n")
        self.assertEqual(out[10], "error: missing argument (usage: mc <power>)\na log line\r\n")

    async def test_nothing_pending_is_dropped(self):
        # A half-typed line (a masked word too), an escape sequence begun, a
        # recalled line cleared: the session stays until the line is done.
        app, uart, task = await self.start()
        for piece, rest, answer in ((b"ma 1", b"2\r", "motor a: 12"),
                                    (b"wifi Net pw", b"4\r", "wifi: credentials saved for 'Net'; wi connects"),
                                    (b"\x1b", b"[A\r", "motor a: 12"),  # (no key yet: no table)
                                    (b"\x1b[A\x15", b"mb 3\r", "motor b: 3")):
            uart.feed(piece)
            await self.idle(app, 3 * IDLE_MS)
            self.assertEqual(self.loaded(), ["session"] if piece == b"\x1b" else ["session", "table"], piece)
            uart.take()
            uart.feed(rest)
            await spin(20)
            self.assertTrue(answer + "\r\n> " in uart.take(), piece)
            await self.idle(app)
            self.assertEqual(self.loaded(), [], piece)
        self.assertEqual(app.state.motors[:2], [12, 3])
        uart.close()
        await spin(5)
        self.assertTrue(task.done())

    async def test_idle_counts_from_the_last_byte(self):
        app, uart, task = await self.start()
        uart.feed(b"st 2 ping\r")
        await spin(20)
        for _ in range(3):  # a byte now and then keeps the parts
            await self.idle(app, IDLE_MS - 2000)
            self.assertEqual(self.loaded(), list(PARTS))
            uart.feed(b" ")
            await spin(5)
            uart.feed(b"\x7f")
            await spin(5)
        await self.idle(app, IDLE_MS - 2000)
        self.assertEqual(self.loaded(), list(PARTS))
        await self.idle(app, 2000)
        self.assertEqual(self.loaded(), [])
        uart.close()
        await spin(5)



class PartFailsTest(IdleTest):
    # A console part that cannot load when a byte comes (a MemoryError on a
    # board whose heap is short; here an import that fails halfway) or that
    # fails while the line is typed: the console says so and drops the rest of
    # that line (a password after it is never echoed), the app runs on, no
    # part is left loaded, and the next line loads them again.
    async def _fail_at(self, module, name, piece):
        saved = getattr(module, name)
        delattr(module, name)
        try:
            self.uart.feed(piece)
            await spin(20)
        finally:
            setattr(module, name, saved)

    async def check(self, interactive, module, name):
        app, uart, task = self.app, self.uart, self.task = await self.start(interactive)
        uart.take()
        await self._fail_at(module, name, b"wifi Home pw123\r")
        out = uart.take()
        self.assertTrue("error: console failed (" in out, out)
        self.assertFalse("pw123" in out or "Home" in out, out)
        self.assertFalse(task.done())
        self.assertEqual((app.exit_reason, app.settings.get("wifi_ssid")), (None, ""))
        self.assertEqual(self.loaded(), [])
        uart.feed(b"ma 6\r")
        await spin(20)
        self.assertEqual(uart.take(), "ma 6\r\nmotor a: 6\r\n> " if interactive else "motor a: 6\n")
        self.assertEqual(app.state.motors[0], 6)
        if interactive:  # the history has the line that ran, not the dropped one
            uart.feed(b"\x1b[A\x1b[A\r")
            await spin(20)
            self.assertEqual(uart.take(), "\r\x1b[K> ma 6\r\nmotor a: 6\r\n> ")
        uart.close()
        await spin(5)
        self.assertTrue(task.done())
        return out

    async def test_a_session_that_cannot_load(self):
        from esp32motor import compat

        out = await self.check(True, compat, "ticks_diff")  # session.py imports it
        self.assertEqual(out, "\r\nerror: console failed (%s); the rest of the line is dropped\r\n> "
                         % out.split("(", 1)[1].split("); ")[0])

    async def test_a_verb_table_that_cannot_load(self):
        await self.check(True, console, "OUTSIDE")  # table.py imports it, with the first word typed

    async def test_a_pipe(self):
        from esp32motor import compat

        out = await self.check(False, compat, "ticks_diff")
        self.assertTrue(out.startswith("error: console failed ("), out)
        self.assertTrue(out.endswith("); the rest of the line is dropped\n"), out)


if __name__ == "__main__":
    unittest.main()
