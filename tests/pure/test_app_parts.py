# App wiring on the simulated board: battery task, display, board config.
import asyncio

from esp32motor import VERSION, display
from esp32motor.display import status_lines
from esp32motor.wiring import init_i2c
from helpers import AsyncTestCase, make_app, spin


class BatteryTaskTest(AsyncTestCase):
    async def test_two_motor_reads_ina219(self):
        app = make_app("two_motor")
        init_i2c(app)
        seen = []
        app.state.subscribe(seen.append)
        t = asyncio.create_task(app.battery_task())
        await spin()
        self.assertEqual((app.state.battery_mv, app.state.battery_pct), (11720, 57))
        self.assertEqual(app.commands.battery(), {"voltage": "11.72", "voltage_mv": 11720, "percentage": 57})
        app.board.ina219.mv = 9000
        await spin()
        self.assertEqual((app.state.battery_mv, app.state.battery_pct), (9000, 0))
        self.assertEqual(seen.count("battery"), 2)
        t.cancel()
        await spin(2)

    async def test_missing_sensor_reads_zero_and_logs_once(self):
        app = make_app("two_motor", ina219=False)
        init_i2c(app)
        t = asyncio.create_task(app.battery_task())
        await spin(30)
        self.assertEqual(app.commands.battery(), {"voltage": "0.00", "voltage_mv": 0, "percentage": 0})
        self.assertEqual(len([l for l in app.logs if "INA219" in l]), 1)
        t.cancel()
        await spin(2)

    async def test_four_motor_reports_zeroes(self):
        app = make_app("four_motor")
        init_i2c(app)
        await app.battery_task()  # returns at once: no sensor in this build
        self.assertEqual(app.state.battery_mv, 0)


class DisplayTest(AsyncTestCase):
    async def test_status_screen_and_flash(self):
        app = make_app("two_motor")
        init_i2c(app)
        oled = app.board.oled
        st = app.state
        st.radio_active, st.ip = "wifi", "192.168.1.100"
        st.battery_mv, st.battery_pct = 11720, 57
        app.commands.set_motors({"a": 75, "b": -50})
        t = asyncio.create_task(display.run(app))
        await spin(5)
        self.assertEqual(oled.screen[:5], ["ESP32 Motor", "WiFi 192.168.1.100"[:16], "v" + VERSION, "Bat 11.72V 57%",
                                           "A  75 B -50"])
        app.commands.flash("WiFi Saved!")
        await spin(5)
        self.assertEqual(oled.screen, ["WiFi Saved!"])
        for _ in range(20):  # the flash goes after about 2 s of board time
            await app.board.sleep_ms(250)
        await spin(5)
        self.assertEqual(oled.screen[0], "ESP32 Motor")
        t.cancel()
        await spin(2)

    def test_lines_for_ble_and_four_motor(self):
        app = make_app("four_motor")
        app.state.radio_active = "ble-fallback"
        app.commands.set_servo(90)
        lines = status_lines(app.state, False)
        self.assertEqual(lines, ["ESP32 Motor", "BLE (no WiFi)", "v" + VERSION, "Bat n/a", "A   0 B   0", "C   0 D   0",
                                 "Servo 90"])
        app.state.probation = True  # the first boot of an update
        self.assertEqual(status_lines(app.state, False)[2], ("v%s probation" % VERSION)[:16])

    def test_no_display_logs_one_line(self):
        app = make_app("four_motor", oled=False)
        init_i2c(app)
        self.assertIsNone(app.display)
        self.assertEqual(len([l for l in app.logs if "display" in l]), 1)


class BoardConfigTest(AsyncTestCase):
    def test_stored_mode_wins_and_bad_config_falls_back(self):
        from esp32motor.app import App

        app = make_app("four_motor")
        app.settings.update({"motor_mode": "two_motor"})
        again = App(app.board, log=app.logs.append)
        self.assertEqual(again.cfg.motor_mode, "two_motor")
        app.settings.update({"board": {"servo_pin": 5, "bogus": 1}})
        again = App(app.board, log=app.logs.append)
        self.assertEqual(again.cfg.servo_pin, 13)
        self.assertTrue(any("invalid configuration" in l for l in app.logs))
        app.settings.update({"board": {"servo_pin": 5}})
        self.assertEqual(App(app.board, log=app.logs.append).cfg.servo_pin, 5)
