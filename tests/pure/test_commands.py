# Device model and command layer on the simulated board's pins.
import unittest

from esp32motor.errors import CommandError
from helpers import make_app

# The command layer's texts, as the API reference gives them.
ANGLE_ERROR = "Angle must be between 0 and 180"
POWER_ERROR = "Power must be between -100 and 100"


class FourMotorTest(unittest.TestCase):
    def setUp(self):
        self.app = make_app("four_motor")
        self.cmd = self.app.commands
        self.st = self.app.state
        self.bank = self.app.board.bank

    def assertRejected(self, fn, *args, message=None):
        before = (list(self.st.motors), self.st.servo_angle, self.bank.applied)
        with self.assertRaises(CommandError) as cm:
            fn(*args)
        if message:
            self.assertEqual(cm.exception.message, message)
        self.assertEqual(cm.exception.status, 400)
        self.assertEqual((list(self.st.motors), self.st.servo_angle, self.bank.applied), before)

    def test_set_motors_partial_and_atomic(self):
        self.cmd.set_motors({"a": 75, "b": -50})
        applied = self.bank.applied
        self.cmd.set_motors({"c": "-50", "d": "+50"})
        self.assertEqual(self.bank.applied, applied + 1)  # one output update
        self.assertEqual(self.st.motors, [75, -50, -50, 50])
        self.assertEqual(self.st.motor_dict(), {"a": 75, "b": -50, "c": -50, "d": 50})

    def test_one_bad_value_changes_nothing(self):
        self.cmd.set_motors({"a": 10})
        self.assertRejected(self.cmd.set_motors, {"a": 20, "b": 101}, message=POWER_ERROR)
        self.assertRejected(self.cmd.set_motors, {"a": 20, "x": 5})
        self.assertEqual(self.st.motors, [10, 0, 0, 0])

    def test_motor_values(self):
        for good, value in (("+5", 5), ("-0", 0), ("007", 7), (-100, -100), (100, 100)):
            self.assertEqual(self.cmd.set_motor("a", good), value)
        for bad in ("101", "-101", "1.5", "", "--5", " 5", "0x10", "1e2", 101, True, None, 2.0):
            self.assertRejected(self.cmd.set_motor, "b", bad, message=POWER_ERROR)

    def test_motor_ids(self):
        for bad in ("x", "A", "", "ab", None, 0):
            self.assertRejected(self.cmd.set_motor, bad, 5)

    def test_pins_duty_and_direction(self):
        self.cmd.set_motors({"a": 100, "b": -50, "c": 0, "d": 1})
        self.assertEqual(self.bank.reading(0), (65535, 1, 0))
        self.assertEqual(self.bank.reading(1), (32767, 0, 1))
        self.assertEqual(self.bank.reading(2), (0, 0, 0))  # 0 coasts
        self.assertEqual(self.bank.reading(3), (655, 1, 0))
        pins = self.app.board.pins
        self.assertEqual(pins.get(25, "freq"), 20000)
        self.assertEqual(pins.get(4, "duty_u16"), 655)

    def test_set_all_and_stop(self):
        self.cmd.set_all_motors("-30")
        self.assertEqual(self.st.motors, [-30] * 4)
        self.cmd.stop_motors("test")
        self.assertEqual(self.st.motors, [0] * 4)
        self.assertEqual(self.st.last_stop, "test")
        for i in range(4):
            self.assertEqual(self.bank.reading(i), (0, 0, 0))

    def test_observers_see_changes_from_any_call(self):
        seen = []
        self.st.subscribe(seen.append)
        self.cmd.set_motor("a", 5)
        self.cmd.set_motor("a", 5)  # no change, no notification
        self.cmd.set_servo(90)
        self.assertEqual(seen, ["motors", "servo"])

    def test_servo_pulses(self):
        pins = self.app.board.pins
        pin = self.app.cfg.servo_pin
        for angle, us in ((0, 500), (90, 1500), (180, 2500), ("+45", 1000), ("007", 577)):
            self.cmd.set_servo(angle)
            self.assertEqual(pins.get(pin, "pulse_us"), us)
        self.assertEqual(pins.get(pin, "freq"), 50)
        for bad in ("181", "-1", "-0", "1.5", "", "abc", 181, -1):
            self.assertRejected(self.cmd.set_servo, bad, message=ANGLE_ERROR)

    def test_config(self):
        self.assertEqual(
            self.cmd.config(),
            {"motor_mode": "four_motor", "motor_count": 4, "motors": ["a", "b", "c", "d"]},
        )

    def test_battery_zero_in_four_motor(self):
        self.assertEqual(self.cmd.battery(), {"voltage": "0.00", "voltage_mv": 0, "percentage": 0})

    def test_wifi_credentials(self):
        self.cmd.set_wifi("MyNetwork", "secret123")
        self.assertEqual(self.app.settings.get("wifi_ssid"), "MyNetwork")
        self.assertEqual(self.st.flash_message, "WiFi Saved!")
        self.cmd.set_wifi(b"Caf\xc3\xa9", b"")
        self.assertEqual(self.app.settings.get("wifi_ssid"), "Caf\u00e9")
        for ssid, pw in (("", "x"), ("x" * 33, ""), ("ok", "p" * 65), (b"\xff\xfe", b""), (5, "")):
            with self.assertRaises(CommandError):
                self.cmd.set_wifi(ssid, pw)
        self.assertEqual(self.app.settings.get("wifi_ssid"), "Caf\u00e9")
        self.assertTrue(all("secret123" not in line for line in self.app.logs))

    def test_radio_mode(self):
        reboots = []
        self.cmd.reboot_hook = reboots.append
        self.cmd.set_radio_mode("wifi")
        self.assertEqual(self.app.settings.get("radio_mode"), "wifi")
        self.assertEqual(len(reboots), 1)
        with self.assertRaises(CommandError):
            self.cmd.set_radio_mode("lte")


class TwoMotorTest(unittest.TestCase):
    def setUp(self):
        self.app = make_app("two_motor")
        self.cmd = self.app.commands
        self.bank = self.app.board.bank
        self.stby = self.app.cfg.stby_pin

    def test_ids_and_config(self):
        self.assertEqual(self.cmd.config(), {"motor_mode": "two_motor", "motor_count": 2, "motors": ["a", "b"]})
        with self.assertRaises(CommandError) as cm:
            self.cmd.set_motor("c", 5)
        self.assertIn("two_motor", cm.exception.message)
        with self.assertRaises(CommandError):
            self.cmd.set_motors({"a": 5, "d": 5})
        self.assertEqual(self.app.state.motors, [0, 0])

    def test_waveshare_pins(self):
        self.assertEqual(self.app.cfg.motor_pins, ((25, 21, 17), (26, 22, 23)))
        self.cmd.set_motors({"a": 50, "b": -100})
        pins = self.app.board.pins
        self.assertEqual((pins.get(25, "duty_u16"), pins.get(21, "value"), pins.get(17, "value")), (32767, 1, 0))
        self.assertEqual((pins.get(26, "duty_u16"), pins.get(22, "value"), pins.get(23, "value")), (65535, 0, 1))

    def test_stby_follows_activity(self):
        pins = self.app.board.pins
        self.assertEqual(pins.get(self.stby, "value"), 0)
        self.cmd.set_motor("a", 10)
        self.assertEqual(pins.get(self.stby, "value"), 1)
        self.cmd.set_motor("b", -10)
        self.assertEqual(pins.get(self.stby, "value"), 1)
        self.cmd.set_motors({"a": 0, "b": 0})
        self.assertEqual(pins.get(self.stby, "value"), 0)
        self.cmd.set_motor("a", 10)
        self.app.shutdown("test")
        self.assertEqual(pins.get(self.stby, "value"), 0)
        self.assertEqual(self.bank.reading(0), (0, 0, 0))


class FourMotorBatteryTest(unittest.TestCase):
    def test_zeroes_whatever_the_state_holds(self):
        app = make_app("four_motor")
        app.state.battery_mv, app.state.battery_pct = 11720, 57
        self.assertEqual(app.commands.battery(), {"voltage": "0.00", "voltage_mv": 0, "percentage": 0})


# The parts the faces load on demand (commands, settings, the ST3215 driver).
PARTS = ("esp32motor.commands.st", "esp32motor.commands.setup", "esp32motor.commands.bridge",
         "esp32motor.commands.factory", "esp32motor.settings.text", "esp32motor.st3215.ops",
         "esp32motor.st3215.admin")


def forget(names):
    # Drops the modules (as a fresh boot: none loaded yet); -> what to put back.
    import sys

    old = {}
    for name in names:
        mod = sys.modules.pop(name, None)
        if mod is not None:
            old[name] = mod
            pkg, _, leaf = name.rpartition(".")
            delattr(sys.modules[pkg], leaf)
    return old


def restore(old):
    import sys

    for name, mod in old.items():
        sys.modules[name] = mod
        pkg, _, leaf = name.rpartition(".")
        setattr(sys.modules[pkg], leaf, mod)


def loaded(names):
    import sys

    return [n for n in names if n in sys.modules]


class OnDemandCommandsTest(unittest.TestCase):
    # The rarely used commands come from modules loaded on first use, each
    # through a forwarding stub of the face: any other name stays an
    # AttributeError.
    def test_rare_commands_and_unknown_names(self):
        cmd = make_app("two_motor").commands
        timeout = cmd.settings.get("motor_timeout_ms")
        self.assertEqual(cmd.get_settings("motor_timeout_ms"), {"motor_timeout_ms": timeout})
        for name in ("no_such_command", "st_no_such_verb", "_private", "__deepcopy__"):
            self.assertFalse(hasattr(cmd, name), name)

    def test_a_typo_fails_where_it_is_made_and_loads_no_part(self):
        # cmd.stop_motor (for stop_motors) raises AttributeError at once: no
        # part of commands, settings or the driver is loaded to look for it.
        from esp32motor.st3215.driver import Driver

        old = forget(PARTS)
        try:
            cmd = make_app("two_motor").commands
            drv = Driver(None, log=lambda *a: None)
            for obj, name in ((cmd, "stop_motor"), (cmd, "st_pingg"), (cmd, "set_settting"), (cmd, "bridge_start"),
                              (cmd.settings, "updates"), (cmd.settings, "from_text"), (drv, "pingg"),
                              (drv, "set_modes")):
                with self.assertRaises(AttributeError):
                    getattr(obj, name)
            self.assertEqual(loaded(PARTS), [])
            # a stub loads its part; a cold part (setup, settings text) is
            # released after its call and loads again for the next
            for _ in range(2):
                self.assertEqual(cmd.get_settings("motor_timeout_ms"), {"motor_timeout_ms": 0})
                self.assertEqual(loaded(PARTS), [])
                with self.assertRaises(CommandError):  # refused: released all the same
                    cmd.set_settings({"motor_timeout_ms": "soon"})
                self.assertEqual(loaded(PARTS), [])
                self.assertEqual(cmd.set_settings({"motor_timeout_ms": "0"})["motor_timeout_ms"], 0)
                self.assertEqual(loaded(PARTS), [])
            self.assertEqual(cmd.st_ids(), [])  # the st verbs stay loaded
            self.assertEqual(loaded(PARTS), ["esp32motor.commands.st"])
        finally:
            forget(PARTS)
            restore(old)

    def test_a_settings_change_loads_the_settings_text_once(self):
        # set_settings holds settings/text.py while the store's update and
        # public use it: one load, one release for the whole change.
        import sys

        import esp32motor

        cmd = make_app("two_motor").commands
        gone = []
        real = esp32motor.release

        def recording(name):
            if name in sys.modules:
                gone.append(name)
            real(name)

        esp32motor.release = recording
        try:
            self.assertEqual(cmd.set_settings({"motor_timeout_ms": "250"})["motor_timeout_ms"], 250)
        finally:
            esp32motor.release = real
        self.assertEqual(gone.count("esp32motor.settings.text"), 1)
        self.assertEqual(gone.count("esp32motor.commands.setup"), 1)

    def test_motor_id_checked_before_power(self):
        cmd = make_app("two_motor").commands
        with self.assertRaises(CommandError) as cm:
            cmd.set_motor("x", 101)
        self.assertEqual(cm.exception.message, "Invalid motor id (motors: a, b)")
