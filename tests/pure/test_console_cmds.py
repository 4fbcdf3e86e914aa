# Every console command and its malformed variants: the exact answer, and
# for errors, no change to motors, servo, pins or settings.
import unittest

from esp32motor import VERSION
from esp32motor.console import session, table
from esp32motor.console.table import execute
from helpers import AsyncTestCase, make_app

POWER = "Power must be between -100 and 100"
ANGLE = "Angle must be between 0 and 180"


class Base(AsyncTestCase):
    mode = "four_motor"

    def setUp(self):
        self.app = make_app(self.mode)
        self.reboots = []
        self.app.commands.reboot_hook = self.reboots.append

    async def say(self, line):
        if isinstance(line, str):
            line = line.encode()
        return await execute(self.app, line)

    def snap(self):
        a = self.app
        return (list(a.state.motors), a.state.servo_angle, a.board.bank.applied,
                repr(a.board.pins.state),
                repr(a.settings.public()), a.settings.get("wifi_password"), len(self.reboots))

    async def rejected(self, line, answer):
        before = self.snap()
        self.assertEqual(await self.say(line), [answer], line)
        self.assertEqual(self.snap(), before, line)


class FourMotorTest(Base):
    async def test_m_sets_all_motors(self):
        self.assertEqual(await self.say("m 50"), ["motors: a=50 b=50 c=50 d=50"])
        self.assertEqual(self.app.board.bank.reading(3), (32767, 1, 0))
        for text, v in (("+5", 5), ("-0", 0), ("007", 7), ("-100", -100), ("100", 100)):
            self.assertEqual(await self.say("m " + text), ["motors: a=%d b=%d c=%d d=%d" % (v, v, v, v)])

    async def test_m_errors(self):
        await self.say("m 10")
        u = " (usage: m <power>)"
        await self.rejected("m", "error: missing argument" + u)
        await self.rejected("m 1 2", "error: too many arguments" + u)
        for bad in ("101", "-101", "1.5", "--5", "+-5", "abc", "0x10", "1e2", "+", "-", "5%", "\uff15",
                    "99999999999999999999"):
            await self.rejected("m " + bad, "error: " + POWER + u)
        self.assertEqual(self.app.state.motors, [10] * 4)

    async def test_single_motors(self):
        self.assertEqual(await self.say("ma 75"), ["motor a: 75"])
        self.assertEqual(await self.say("mb -50"), ["motor b: -50"])
        self.assertEqual(await self.say("mc +5"), ["motor c: 5"])
        self.assertEqual(await self.say("md 007"), ["motor d: 7"])
        self.assertEqual(await self.say("  ma\t-0  "), ["motor a: 0"])
        self.assertEqual(self.app.state.motors, [0, -50, 5, 7])
        self.assertEqual(self.app.board.bank.reading(1), (32767, 0, 1))

    async def test_single_motor_errors(self):
        for m in "abcd":
            u = " (usage: m%s <power>)" % m
            await self.rejected("m" + m, "error: missing argument" + u)
            await self.rejected("m%s 5 6" % m, "error: too many arguments" + u)
            for bad in ("101", "1.5", "--5", "x"):
                await self.rejected("m%s %s" % (m, bad), "error: " + POWER + u)

    async def test_servo(self):
        pin = self.app.cfg.servo_pin
        for text, v, us in (("90", 90, 1500), ("+45", 45, 1000), ("007", 7, 577), ("0", 0, 500), ("180", 180, 2500)):
            self.assertEqual(await self.say("servo " + text), ["servo: %d" % v])
            self.assertEqual(self.app.board.pins.get(pin, "pulse_us"), us)
        u = " (usage: servo <angle>)"
        for bad in ("181", "-1", "-0", "1.5", "--5", "abc", "256"):
            await self.rejected("servo " + bad, "error: " + ANGLE + u)
        await self.rejected("servo", "error: missing argument" + u)
        await self.rejected("servo 1 2", "error: too many arguments" + u)

    async def test_battery_config_reboot(self):
        self.assertEqual(await self.say("battery"), ["battery: 0.00 V (0 mV), 0%"])
        self.assertEqual(await self.say("config"), ["config: four_motor, 4 motors (a, b, c, d)"])
        await self.rejected("battery now", "error: too many arguments (usage: battery)")
        await self.rejected("config 1", "error: too many arguments (usage: config)")
        await self.rejected("reboot now", "error: too many arguments (usage: reboot)")
        self.assertEqual(await self.say("reboot"), ["rebooting"])
        self.assertEqual(self.reboots, ["console"])

    async def test_wifi(self):
        s = self.app.settings
        self.assertEqual(await self.say("wifi MyNetwork secret123"),
                         ["wifi: credentials saved for 'MyNetwork'; wi connects"])
        self.assertEqual((s.get("wifi_ssid"), s.get("wifi_password")), ("MyNetwork", "secret123"))
        self.assertEqual(self.app.state.flash_message, "WiFi Saved!")
        self.assertEqual(await self.say("wifi Caf\u00e9"),
                         ["wifi: credentials saved for 'Caf\u00e9' (open network); wi connects"])
        self.assertEqual((s.get("wifi_ssid"), s.get("wifi_password")), ("Caf\u00e9", ""))
        await self.say("wifi Home hunter22")
        u = " (usage: wifi <ssid> [<password>])"
        await self.rejected("wifi", "error: missing argument" + u)
        await self.rejected("wifi My Home pw", "error: SSID and password cannot contain spaces here; "
                                               "use the BLE WiFi Config characteristic" + u)
        await self.rejected("wifi " + "s" * 33 + " pw", "error: SSID must be 1-32 bytes" + u)
        await self.rejected("wifi ok " + "p" * 65, "error: Password must be at most 64 bytes" + u)
        self.assertEqual((s.get("wifi_ssid"), s.get("wifi_password")), ("Home", "hunter22"))
        for line in self.app.logs:
            self.assertFalse("secret123" in line or "hunter22" in line, line)

    async def test_radio_modes(self):
        await self.say("wifi Home pw")
        self.assertEqual(await self.say("wi"), ["radio: wifi boot mode stored, rebooting"])
        self.assertEqual(self.app.settings.get("radio_mode"), "wifi")
        self.assertEqual(await self.say("ble"), ["radio: ble boot mode stored, rebooting"])
        self.assertEqual(self.app.settings.get("radio_mode"), "ble")
        self.assertEqual(len(self.reboots), 2)
        await self.rejected("wi now", "error: too many arguments (usage: wi)")
        await self.rejected("ble 1", "error: too many arguments (usage: ble)")

    async def test_wi_without_credentials_says_so(self):
        self.assertEqual(await self.say("wi"), ["radio: wifi boot mode stored, rebooting "
                                                "(no WiFi credentials stored: that boot falls back to BLE at once)"])

    async def test_unknown_and_empty(self):
        await self.rejected("x", "error: unknown command 'x' (try help)")
        await self.rejected("MA 5", "error: unknown command 'MA' (try help)")
        await self.rejected("ma5", "error: unknown command 'ma5' (try help)")
        await self.rejected("me 5", "error: unknown command 'me' (try help)")
        await self.rejected("\u00e9t\u00e9 1", "error: unknown command '\u00e9t\u00e9' (try help)")
        self.assertEqual(await self.say(""), [])
        self.assertEqual(await self.say("   "), [])
        await self.rejected(b"ma \xff\xfe", "error: line is not valid UTF-8 text")
        await self.rejected(b"\xc3", "error: line is not valid UTF-8 text")

    async def test_help(self):
        lines = await self.say("help")
        self.assertEqual(lines[0], "commands:")
        text = "\n".join(lines)
        for usage in ("wifi <ssid> [<password>]", "wi ", "ble ", "m <power>", "ma <power>", "mb <power>",
                      "mc <power>", "md <power>", "st list", "st scan [<from> <to>]",
                      "st all <id>=<pos> ... [speed <s>] [acc <a>]", "st <id> pos <v> [speed <s>] [acc <a>]",
                      "st torque <0|1>", "st <id> torque <0|1>", "st <id> setid <new>", "st <id> ping",
                      "st <id> state", "st telemetry [<hz>|off] [ids <id>,...|all]", "help", "status", "servo <angle>",
                      "battery", "config", "reboot"):
            self.assertTrue("  " + usage in text, usage)
        self.assertEqual(await self.say("help m"), ["m <power>  set all motors (-100..100)"])
        self.assertEqual(len(await self.say("help st")), 10)
        await self.rejected("help nope", "error: unknown command 'nope' (usage: help [<command>])")
        await self.rejected("help m m", "error: too many arguments (usage: help [<command>])")

    async def test_help_lists_the_table(self):
        # help prints each entry's usage and text once, in the table's order;
        # help <verb> the same rows (for st, each st verb).
        from esp32motor.console.help import TEXT

        every = list(table.entries())
        rows = [(e, TEXT[e[table.NAME]]) for e in every if e[table.NAME] in TEXT]
        lines = (await self.say("help"))[1:]
        self.assertEqual(len(lines), len(rows))
        for line, (e, text) in zip(lines, rows):
            self.assertEqual(line, "  %-38s %s" % (table.usage(e), text))
        st = [(e, text) for e, text in rows if e[table.NAME].split()[0] == "st"]
        self.assertEqual(await self.say("help st"), ["%-38s %s" % (table.usage(e), text) for e, text in st])
        self.assertEqual(len({table.usage(e) for e in every}), len(every))  # each usage once

    def test_every_verb_has_its_help_text(self):
        # help.py's texts name the table's verbs: each but the st catch-all
        # (which help does not list) has one, and none names a verb that is not
        from esp32motor.console.help import TEXT

        names = [e[table.NAME] for e in table.entries()]
        self.assertEqual(len(set(names)), len(names))
        self.assertEqual(sorted(TEXT), sorted(n for n in names if n != "st"))
        self.assertEqual(len(names), table.VERBS.count("\n"))  # one entry a line, each parsed

    async def test_cold_parts_are_released_after_each_call(self):
        # help, setup, info and ota keep nothing between lines: each is
        # forgotten after its line (also when the line fails) and works again
        # on the next; st and the table stay.
        import sys

        import esp32motor
        from esp32motor import console

        for line, part in (("help", "help"), ("help m", "help"), ("help nope", "help"), ("get", "setup"),
                           ("get motor_timeout_ms", "setup"), ("set nope 1", "setup"),
                           ("set motor_timeout_ms 900", "setup"), ("set api_token", "setup"),
                           ("factory-reset", "setup"), ("wifi-forget", "setup"), ("reboot", "setup"),
                           ("bridge tcp", "setup"), ("ota status", "ota"),
                           ("ota nope", "ota"), ("status", "info"), ("battery", "info"), ("config", "info"),
                           ("version", "info"), ("version 1", "info")):
            name = "esp32motor.console." + part
            first = await self.say(line)
            self.assertFalse(name in sys.modules, line)
            self.assertFalse(part in console.__dict__, line)
            self.assertEqual(await self.say(line), first, line)  # loaded again, the same answer
            self.assertFalse(name in sys.modules, line)
        self.assertEqual((await self.say("help"))[0], "commands:")
        for line in ("get", "get motor_timeout_ms", "set motor_timeout_ms 800", "set hostname robot"):
            esp32motor.release("esp32motor.settings.text")
            await self.say(line)
            self.assertFalse("esp32motor.settings.text" in sys.modules, line)  # the settings' cold part too
        self.assertEqual(await self.say("get motor_timeout_ms"), ["motor_timeout_ms = 800"])
        await self.say("st list")
        self.assertTrue("esp32motor.console.st" in sys.modules)
        self.assertTrue("esp32motor.console.table" in sys.modules)
        await self.say("status")
        await self.say("ma 10")
        self.assertTrue("esp32motor.console.st" in sys.modules)

    async def test_status(self):
        await self.say("ma 20")
        await self.say("servo 90")
        self.assertEqual(await self.say("status"), [
            "status:",
            "  build: four_motor",
            "  radio: boot mode ble, active none, wifi off",
            "  motors: a=20 b=0 c=0 d=0",
            "  servo: 90",
            "  battery: 0.00 V (0 mV), 0%",
            "  st3215: ids none, bus unavailable",
            "  last stop: none",
            "  firmware: esp32motor " + VERSION,
        ])
        st = self.app.state
        st.radio_mode, st.radio_active, st.wifi_status, st.ip = "wifi", "wifi", "connected", "192.168.1.100"
        st.st_ids, st.st_impl = [1, 2], "c"
        lines = await self.say("status")
        self.assertEqual(lines[2], "  radio: boot mode wifi, active wifi, wifi connected, IP 192.168.1.100")
        self.assertEqual(lines[6], "  st3215: ids 1 2, bus C module")
        await self.rejected("status x", "error: too many arguments (usage: status)")

    async def test_a_fault_is_an_error_line(self):
        def broken(values):
            raise OSError(28)  # ENOSPC: flash full

        self.app.settings.update = broken
        r = await self.say("wifi Net pw")
        self.assertEqual(len(r), 1)
        self.assertTrue(r[0].startswith("error: command failed ("), r)
        self.assertTrue("usage" not in r[0], r)  # a fault, not a typing mistake

    def test_every_entry_names_its_function(self):
        # the table is the dispatch: each entry's part has the function it names
        for e in table.entries():
            self.assertTrue(callable(table.function(e)[0]), e[table.NAME])
            fewest, most = e[table.FEWEST], e[table.MOST]
            if fewest is None:  # the function counts the words itself
                self.assertEqual(most, None, e)
            elif most is not None:
                self.assertTrue(0 <= fewest <= most, e)

    def test_secret_words_come_from_the_table(self):
        secret = [(e[table.NAME], e[table.SECRET]) for e in table.entries() if e[table.SECRET]]
        self.assertEqual(sorted(secret), [("set", 2), ("wifi", 2)])
        for name, k in secret:
            self.assertEqual(session.secret_from(name.encode() + b" a b c"), len(name) + 3)
            self.assertEqual(session.secret_from(name.encode() + b" a"), -1)


class TwoMotorTest(Base):
    mode = "two_motor"

    async def test_c_and_d_say_why(self):
        for m in "cd":
            why = "error: Motor '%s' is not available in the two_motor build (motors: a, b) (usage: m%s <power>)" % (m, m)
            await self.rejected("m%s 5" % m, why)
            await self.rejected("m" + m, why)
            await self.rejected("m%s 1.5" % m, why)

    async def test_motors_and_config(self):
        self.assertEqual(await self.say("m -30"), ["motors: a=-30 b=-30"])
        self.assertEqual(await self.say("mb 100"), ["motor b: 100"])
        self.assertEqual(self.app.board.pins.get(self.app.cfg.stby_pin, "value"), 1)
        self.assertEqual(await self.say("config"), ["config: two_motor, 2 motors (a, b)"])

    async def test_battery_reads_the_state(self):
        self.app.state.battery_mv, self.app.state.battery_pct = 11720, 57
        self.assertEqual(await self.say("battery"), ["battery: 11.72 V (11720 mV), 57%"])

    async def test_status_flags_a_low_battery(self):
        st = self.app.state
        st.battery_mv, st.battery_pct, st.low_battery = 9500, 14, True
        self.assertTrue("  battery: 9.50 V (9500 mV), 14%, LOW: motors refused" in await self.say("status"))
