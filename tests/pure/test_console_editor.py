# The console's line editor on byte sequences, and the console loop around
# it (prompt, one answer per line, log lines redrawn around the typed line).
import unittest

from esp32motor import console
from esp32motor.console import MAX_LINE, TOO_LONG
from esp32motor.console.session import Console, LineEditor, secret_from
from helpers import AsyncTestCase, make_app
from simulator.board import SimUart0


class Editor:
    # A LineEditor writing into a buffer; feed() returns the finished lines.
    def __init__(self, echo=True, secret=None):
        self.out = bytearray()
        self.ed = LineEditor(self.out.extend, echo, secret)

    def feed(self, data):
        lines = []
        for c in data:
            r = self.ed.feed(c)
            if r is not None:
                lines.append(r)
        return lines

    def take(self):
        b = bytes(self.out)
        self.out[:] = b""
        return b


class LineEditorTest(unittest.TestCase):
    def test_echo_and_enter(self):
        e = Editor()
        self.assertEqual(e.feed(b"ma 5"), [])
        self.assertEqual(e.take(), b"ma 5")
        self.assertEqual(e.feed(b"\r"), [b"ma 5"])
        self.assertEqual(e.take(), b"\r\n")

    def test_backspace_and_delete(self):
        e = Editor()
        self.assertEqual(e.feed(b"mx\x7fa 55\x08\r"), [b"ma 5"])
        self.assertEqual(e.take(), b"mx\x08 \x08a 55\x08 \x08\r\n")
        self.assertEqual(e.feed(b"\x7f\x08\x7fm 1\r"), [b"m 1"])  # nothing to erase: no output
        self.assertEqual(e.take(), b"m 1\r\n")

    def test_backspace_removes_a_whole_utf8_character(self):
        e = Editor()
        self.assertEqual(e.feed("caf\u00e9\x7fe\r".encode()), [b"cafe"])

    def test_cr_lf_crlf(self):
        e = Editor(echo=False)
        self.assertEqual(e.feed(b"a\rb\nc\r\nd\n\re"), [b"a", b"b", b"c", b"d", b""])
        self.assertEqual(e.feed(b"\r"), [b"e"])
        # CRLF split across two reads is still one line end
        self.assertEqual(e.feed(b"f\r"), [b"f"])
        self.assertEqual(e.feed(b"\ng\n"), [b"g"])
        self.assertEqual(e.take(), b"")  # no echo at all without a terminal

    def test_line_limit(self):
        e = Editor()
        self.assertEqual(e.feed(b"x" * MAX_LINE + b"\n"), [b"x" * MAX_LINE])
        e.take()
        self.assertEqual(e.feed(b"y" * (MAX_LINE + 50) + b"\r\n"), [TOO_LONG])
        self.assertEqual(e.take(), b"y" * MAX_LINE + b"\x07\r\n")  # echo stops, one bell
        self.assertEqual(e.feed(b"m 1\r"), [b"m 1"])  # the next line is fresh

    def test_every_byte_value(self):
        e = Editor()
        data = bytes(b for b in range(256) if b not in (10, 13))
        self.assertEqual(e.feed(data), [])
        # control bytes are dropped, DEL erased '~', ESC did not eat a printable
        self.assertEqual(e.feed(b"\r"), [bytes(range(0x20, 0x7E)) + bytes(range(0x80, 0x100))])
        e.feed(bytes(range(256)) * 3 + b"\r")
        self.assertEqual(e.feed(b"help\r"), [b"help"])

    def test_tab_is_a_space_and_ctrl_u_clears(self):
        e = Editor()
        self.assertEqual(e.feed(b"ma\t5\r"), [b"ma 5"])
        e.take()
        self.assertEqual(e.feed(b"garbage\x15m 0\r"), [b"m 0"])
        self.assertEqual(e.take(), b"garbage\r\x1b[K> m 0\r\n")

    def test_history(self):
        e = Editor()
        e.feed(b"ma 1\rmb 2\rmb 2\r")
        e.take()
        self.assertEqual(e.ed.history, [b"ma 1", b"mb 2"])  # repeats kept once
        self.assertEqual(e.feed(b"mc\x1b[A"), [])  # up: the last line, draft kept
        self.assertEqual(e.take(), b"mc\r\x1b[K> mb 2")
        self.assertEqual(e.feed(b"\x1bOA\x1b[A"), [])  # up (application mode), then at the top
        self.assertEqual(e.take(), b"\r\x1b[K> ma 1")
        self.assertEqual(e.feed(b"\x1b[B\x1b[B"), [])  # down twice: back to the draft
        self.assertEqual(e.take(), b"\r\x1b[K> mb 2\r\x1b[K> mc")
        self.assertEqual(e.feed(b"\x1b[B\x1b[3~\x1b[D d 3\r"), [b"mc d 3"])  # other keys ignored
        self.assertEqual(e.feed(b"\x1b[A\r"), [b"mc d 3"])

    def test_history_is_short(self):
        e = Editor(echo=False)
        for i in range(20):
            e.feed(b"m %d\r" % i)
        self.assertEqual(len(e.ed.history), 8)
        self.assertEqual(e.ed.history[-1], b"m 19")

    def test_broken_escape_does_not_eat_enter(self):
        e = Editor(echo=False)
        self.assertEqual(e.feed(b"ble\x1b\r"), [b"ble"])
        self.assertEqual(e.feed(b"wi\x1b[1;\r"), [b"wi"])
        self.assertEqual(e.feed(b"\x1bxm 1\r"), [b"m 1"])  # ESC + key: both dropped

    def test_password_is_masked_and_not_in_history(self):
        e = Editor(secret=secret_from)
        self.assertEqual(e.feed("wifi  Caf\u00e9 s3cr\u00e9t\r".encode()), ["wifi  Caf\u00e9 s3cr\u00e9t".encode()])
        self.assertEqual(e.take(), "wifi  Caf\u00e9 ******\r\n".encode())
        self.assertEqual(e.ed.history, [])
        e.feed(b"wifi OpenNet\r")  # nothing secret in it
        self.assertEqual(e.ed.history, [b"wifi OpenNet"])
        e.take()
        e.feed(b"wifi net pw\x7f\x7fab")
        self.assertEqual(e.take(), b"wifi net **\x08 \x08\x08 \x08**")
        self.assertEqual(e.ed.visible(), b"wifi net **")

    def test_the_verb_table_is_read_once_per_verb_however_many_keys(self):
        # Each key typed asks where the secret part starts (for the echo):
        # the table is looked up when the verb changes, not on every key
        # (each lookup parses the verb's entries: garbage on every key).
        from esp32motor.console import table

        calls = []
        real = table.secret

        def counting(verb):
            calls.append(verb)
            return real(verb)

        table.secret = counting
        try:
            e = Editor(secret=secret_from)
            self.assertEqual(e.feed(b"st all 1=100 2=200 speed 900\r"), [b"st all 1=100 2=200 speed 900"])
            self.assertEqual(e.feed(b"wifi net pw\r"), [b"wifi net pw"])
            self.assertTrue(e.take().endswith(b"wifi net **\r\n"))
        finally:
            table.secret = real
        # once per key of the verb itself, never for the rest of the line
        self.assertEqual(calls, ["s", "st", "w", "wi", "wif", "wifi"])

    def test_secret_offsets(self):
        for text, k in ((b"wifi a b", 7), (b"  wifi  a  bc d", 11), (b"wifi a", -1), (b"wifi a ", -1),
                        (b"wifix a b", -1), (b"ma 1 2", -1), (b"", -1), (b"\xff a b", -1)):
            self.assertEqual(secret_from(bytearray(text)), k)


class ConsoleTest(AsyncTestCase):
    def console(self, interactive, **kw):
        self.uart = SimUart0(interactive)
        self.app = make_app(**kw)
        # log lines go to the same stream, as print() does on UART0
        self.app.log.out = lambda *a: self.uart.write((" ".join(str(x) for x in a) + "\r\n").encode())
        self.con = Console(self.app, self.uart)
        self.app.log.guard = self.con.draw
        return self.con

    async def test_pipe_one_answer_line_per_command(self):
        con = self.console(False)
        await con.feed(b"ma 5\n\nservo 90\r\nbogus\nma\n" + b"z" * 300 + b"\nconfig\n")
        self.assertEqual(self.uart.take().split("\n"), [
            "motor a: 5",
            "servo: 90",
            "error: unknown command 'bogus' (try help)",
            "error: missing argument (usage: ma <power>)",
            "error: line longer than 256 bytes, discarded",
            "config: four_motor, 4 motors (a, b, c, d)",
            "",
        ])
        self.assertEqual(self.app.state.motors, [5, 0, 0, 0])

    async def test_terminal_prompt_and_echo(self):
        con = self.console(True)
        await con.feed(b"mb -7\r")
        self.assertEqual(self.uart.take(), "mb -7\r\nmotor b: -7\r\n> ")
        await con.feed(b"\xff\xfe\x01\r")
        self.assertEqual(bytes(self.uart.out), b"\xff\xfe\r\nerror: line is not valid UTF-8 text\r\n> ")

    async def test_log_line_redraws_the_partial_line(self):
        con = self.console(True)
        await con.feed(b"ma 4")
        self.uart.take()
        self.app.log("ble: write handle 0x0012 data 01 02")
        self.assertEqual(self.uart.take(), "\r\x1b[Kble: write handle 0x0012 data 01 02\r\n> ma 4")
        await con.feed(b"2\r")
        self.assertEqual(self.uart.take(), "2\r\nmotor a: 42\r\n> ")

    async def test_log_line_while_a_command_runs_waits_for_the_answer(self):
        con = self.console(True)
        self.app.commands.reboot_hook = None  # the log line, not the reboot
        await con.feed(b"reboot\r")
        out = self.uart.take()
        # the command's own log line comes first, then its answer, one prompt
        self.assertEqual(out, "reboot\r\nrebooting: console\r\nrebooting\r\n> ")

    async def test_a_console_change_is_not_logged_again(self):
        # The answer says it; the log line is for changes made elsewhere.
        con = self.console(True)
        await con.feed(b"wifi Net pw1234\r")
        out = self.uart.take()
        self.assertEqual(out, "wifi Net ******\r\nwifi: credentials saved for 'Net'; wi connects\r\n> ")
        self.assertFalse("pw1234" in out)
        await con.feed(b"set ble_disconnect_stop 0\r")
        # (set values are masked while typed)
        self.assertEqual(self.uart.take(), "set ble_disconnect_stop *\r\nsettings: ble_disconnect_stop = 0\r\n> ")
        self.app.commands.set_setting("ble_disconnect_stop", "1")  # from HTTP: logged, as the console prints
        self.assertEqual(self.uart.take(), "\r\x1b[Ksettings: ble_disconnect_stop = 1\r\n> ")

    async def test_pipe_log_lines_are_not_redrawn(self):
        con = self.console(False)
        await con.feed(b"ma 4")
        self.app.log("hello")
        self.assertEqual(self.uart.take(), "hello\r\n")

    async def test_run_until_input_closes(self):
        self.console(False)
        self.app.board.console_io = self.uart
        self.uart.feed(b"m 3\nbattery\n")
        self.uart.close()
        await console.run(self.app)
        self.assertEqual(self.uart.take(), "motors: a=3 b=3 c=3 d=3\nbattery: 0.00 V (0 mV), 0%\n"
                                           "console: input closed, other interfaces keep running\r\n")
        self.assertIsNone(self.app.log.guard)

    async def test_no_console_on_the_board(self):
        app = make_app()
        await console.run(app)  # returns at once
        self.assertEqual(app.logs, [])
