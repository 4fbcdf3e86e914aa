# Stop on loss of control, the low-battery cutoff and live settings, on the
# simulated board with a manual clock.
import asyncio
import unittest

from esp32motor.errors import CommandError
from esp32motor.wiring import init_i2c
from helpers import AsyncTestCase, make_app, tempdir


class TimeoutTest(unittest.TestCase):
    def setUp(self):
        self.app = make_app("four_motor")
        self.cmd = self.app.commands
        self.st = self.app.state
        self.clock = self.app.board.clock

    def later(self, ms):
        self.clock.now += ms
        self.app.check()

    def test_off_by_default_keeps_set_and_hold(self):
        self.cmd.set_motor("a", 40)
        self.later(3600 * 1000)
        self.assertEqual(self.st.motors, [40, 0, 0, 0])

    def test_setting_applies_live_and_stops_with_reason(self):
        self.cmd.set_setting("motor_timeout_ms", "500")
        self.cmd.set_motors({"a": 30, "b": -30})
        self.later(499)
        self.assertEqual(self.st.motors, [30, -30, 0, 0])
        self.later(1)
        self.assertEqual(self.st.motors, [0, 0, 0, 0])
        self.assertEqual(self.st.last_stop, "timeout")
        self.assertTrue("motors stopped: timeout" in self.app.logs)
        self.assertEqual(self.app.board.bank.reading(0), (0, 0, 0))
        self.cmd.set_motor("a", 10)  # a new command drives again
        self.assertEqual(self.st.motors[0], 10)

    def test_heartbeat_and_commands_keep_it_alive(self):
        self.cmd.set_setting("motor_timeout_ms", "300")
        self.cmd.set_motor("a", 50)
        for _ in range(10):
            self.later(200)
            self.cmd.heartbeat()
        self.later(200)
        self.cmd.set_motor("b", 5)
        self.later(200)
        self.assertEqual(self.st.motors[:2], [50, 5])
        self.later(100)
        self.assertEqual(self.st.motors, [0, 0, 0, 0])

    def test_rejected_command_is_not_a_sign_of_life(self):
        self.cmd.set_setting("motor_timeout_ms", "300")
        self.cmd.set_motor("a", 50)
        self.later(200)
        with self.assertRaises(CommandError):
            self.cmd.set_motor("a", 500)
        self.later(100)
        self.assertEqual(self.st.motors[0], 0)

    def test_client_lease_is_shorter_and_ends_with_its_stop(self):
        self.cmd.set_setting("motor_timeout_ms", "5000")
        self.assertEqual(self.cmd.heartbeat(timeout_ms=800), {"ok": True, "timeout_ms": 800})
        self.cmd.set_motor("a", 20)
        self.later(800)
        self.assertEqual(self.st.last_stop, "timeout")
        self.assertEqual(self.cmd.motor_timeout_ms(), 5000)
        self.cmd.set_setting("motor_timeout_ms", "0")
        self.cmd.heartbeat(timeout_ms="1000")
        self.assertEqual(self.cmd.motor_timeout_ms(), 1000)
        for bad in (-1, "x", 600001, "1.5"):
            with self.assertRaises(CommandError):
                self.cmd.heartbeat(timeout_ms=bad)
        self.assertEqual(self.cmd.motor_timeout_ms(), 1000)


    def test_lease_of_a_client_that_went_quiet_ends(self):
        self.cmd.heartbeat(timeout_ms=2000)  # a page over HTTP, then closed
        self.later(2000)
        self.assertEqual(self.cmd.motor_timeout_ms(), 0)
        self.cmd.set_motor("a", 30)  # a curl user afterwards: set and hold again
        self.later(60000)
        self.assertEqual(self.st.motors[0], 30)


class LowBatteryTest(unittest.TestCase):
    def setUp(self):
        self.app = make_app("two_motor")
        init_i2c(self.app)
        self.cmd = self.app.commands
        self.st = self.app.state
        self.clock = self.app.board.clock

    def battery(self, mv, ms=0):
        # The battery task's reading, then the safety check `ms` later.
        self.st.battery_mv = mv
        self.clock.now += ms
        self.app.check()

    def test_cutoff_after_five_seconds_and_recovery(self):
        self.cmd.set_motors({"a": 60, "b": 60})
        self.battery(9500)
        self.battery(9500, 4900)
        self.assertEqual(self.st.motors, [60, 60])  # a dip shorter than 5 s is fine
        self.battery(9500, 100)
        self.assertEqual(self.st.motors, [0, 0])
        self.assertEqual(self.st.last_stop, "low battery")
        self.assertTrue(self.st.low_battery)
        with self.assertRaises(CommandError) as cm:
            self.cmd.set_motor("a", 10)
        self.assertEqual(cm.exception.status, 409)
        self.assertEqual(cm.exception.message, "Battery low (9.50 V, cutoff 9.60 V): motors stay off until it reads 9.90 V")
        self.assertEqual(self.st.motors, [0, 0])
        self.cmd.set_motors({"a": 0, "b": 0})  # zero is always allowed
        self.battery(9899, 10000)
        self.assertTrue(self.st.low_battery)
        self.battery(9900, 100)
        self.assertFalse(self.st.low_battery)
        self.cmd.set_motor("a", 10)
        self.assertEqual(self.st.motors, [10, 0])

    def test_short_dips_do_not_add_up(self):
        self.cmd.set_motor("a", 60)
        for _ in range(5):
            self.battery(9000, 100)
            self.battery(9000, 3000)
            self.battery(9700, 100)
        self.assertFalse(self.st.low_battery)
        self.assertEqual(self.st.motors[0], 60)

    def test_threshold_is_live_and_zero_turns_it_off(self):
        self.cmd.set_setting("low_battery_mv", "11000")
        self.cmd.set_motor("a", 60)
        self.battery(10900)
        self.battery(10900, 5000)
        self.assertTrue(self.st.low_battery)
        self.cmd.set_setting("low_battery_mv", "0")
        self.battery(10900, 100)
        self.assertFalse(self.st.low_battery)
        self.cmd.set_motor("a", 60)
        self.assertEqual(self.st.motors[0], 60)

    def test_no_reading_is_no_cutoff(self):
        self.cmd.set_motor("a", 60)
        self.battery(0)
        self.battery(0, 10000)
        self.assertFalse(self.st.low_battery)

    def test_oled_says_it(self):
        from esp32motor.display import status_lines

        self.cmd.set_motor("a", 60)
        self.battery(9400)
        self.battery(9400, 5000)
        lines = status_lines(self.st, True)
        self.assertTrue("LOW BAT 9.40V" in lines)
        self.assertTrue(all(len(l) <= 16 for l in lines))

    def test_four_motor_has_no_cutoff(self):
        app = make_app("four_motor")
        app.commands.set_motor("a", 60)
        app.state.battery_mv = 5000
        app.board.clock.now += 10000
        app.check()
        self.assertEqual(app.state.motors[0], 60)


class SettingsCommandTest(unittest.TestCase):
    def setUp(self):
        self.app = make_app("four_motor")
        self.cmd = self.app.commands

    def test_get_and_set_mask_secrets(self):
        self.cmd.set_wifi("net", "hunter22-unique")
        self.cmd.set_setting("api_token", "tok-unique")
        every = self.cmd.get_settings()
        for name in ("motor_timeout_ms", "ble_disconnect_stop", "low_battery_mv", "api_token", "hostname", "watchdog_s"):
            self.assertTrue(name in every, name)
        self.assertEqual(every["wifi_password"], "********")
        self.assertEqual(every["api_token"], "********")
        self.assertEqual(self.cmd.get_settings("hostname"), {"hostname": "esp32-motor"})
        out = self.cmd.set_settings({"hostname": "robot-1", "motor_timeout_ms": "250"})
        self.assertEqual((out["hostname"], out["motor_timeout_ms"]), ("robot-1", 250))
        text = repr(self.app.logs) + repr(out)
        self.assertFalse("hunter22-unique" in text)
        self.assertFalse("tok-unique" in text)

    def test_all_or_nothing_and_errors(self):
        before = self.cmd.get_settings()
        for texts, message in (
            ({"motor_timeout_ms": "100", "watchdog_s": "99999"}, "watchdog_s must be between 0 and 3600"),
            ({"nope": "1"}, "Unknown setting 'nope'"),
            ({"ble_disconnect_stop": "maybe"}, "ble_disconnect_stop must be 0 or 1"),
            ({"board": "{}"}, "board is set by the build or deploy tool"),
            ({}, "No setting given"),
        ):
            with self.assertRaises(CommandError) as cm:
                self.cmd.set_settings(texts)
            self.assertEqual(cm.exception.message, message)
            self.assertEqual(cm.exception.status, 400)
        self.assertEqual(self.cmd.get_settings(), before)
        with self.assertRaises(CommandError):
            self.cmd.get_settings("nope")

    def test_persisted(self):
        from esp32motor.settings import Settings

        self.cmd.set_setting("ble_disconnect_stop", "off")
        self.assertEqual(Settings(self.app.board.storage).get("ble_disconnect_stop"), False)


class WatchdogFeedTest(AsyncTestCase):
    async def test_fed_four_times_per_timeout_at_most_every_second(self):
        from esp32motor.safety.watchdog import feed_watchdog
        from simulator.board import Clock, SimBoard, yield_now

        for seconds, period in ((1, 250), (2, 500), (60, 1000)):
            board = SimBoard(tempdir(), clock=Clock(manual=True))
            wdt = board.watchdog(seconds)
            t = asyncio.create_task(feed_watchdog(board, wdt, seconds))
            try:
                for _ in range(10):
                    await yield_now()
            finally:
                t.cancel()  # a manual-clock task left running would spin forever
                await yield_now()
            self.assertTrue(wdt.feeds >= 5)
            self.assertEqual(board.clock.now, wdt.feeds * period)  # feed, sleep, feed...


class BleDisconnectTest(unittest.TestCase):
    def test_setting_decides_live(self):
        from esp32motor.ble import Gatt

        app = make_app("two_motor")
        gatt = Gatt(app)
        app.commands.set_motors({"a": 30, "b": 30})
        app.commands.set_setting("ble_disconnect_stop", "0")
        gatt.disconnected("central")
        self.assertEqual(app.state.motors, [30, 30])  # turned off: keeps driving
        app.commands.set_setting("ble_disconnect_stop", "1")
        gatt.disconnected("central")
        self.assertEqual(app.state.motors, [0, 0])
        self.assertEqual(app.state.last_stop, "ble disconnect")
        gatt.close()


class OwnCommandSettingsTest(unittest.TestCase):
    # WiFi credentials and modes keep their own commands' rules.
    def test_refused_by_set(self):
        app = make_app()
        for name in ("wifi_ssid", "wifi_password", "radio_mode", "motor_mode"):
            with self.assertRaises(CommandError) as cm:
                app.commands.set_setting(name, "x")
            self.assertTrue(cm.exception.message.startswith(name + " is set with: "))
        self.assertEqual(app.settings.get("wifi_ssid"), "")
        self.assertEqual(app.settings.get("radio_mode"), "ble")
