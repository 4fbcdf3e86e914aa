# Radio state machine on the simulated WLAN with a manual clock: every
# transition of the boot-mode rules, without real waiting.
import asyncio

from esp32motor import display
from esp32motor import radio
from esp32motor.radio import RETRY_MS, WIFI_TIMEOUT_MS
from helpers import AsyncTestCase, make_app


async def until(pred, limit=20000):
    for _ in range(limit):
        if pred():
            return True
        await asyncio.sleep(0)
    return False


class RadioTest(AsyncTestCase):
    def start(self, settings=None, wifi_fail=False, prepare=None):
        app = self.app = make_app(wifi_fail=wifi_fail)
        if settings:
            app.settings.update(settings)
        if prepare:
            prepare(app.board.wlan())
        # the front ends the radio starts, recorded (they have their own tests)
        self.started = []
        app.start_http = lambda: self.started.append(("http", app.board.ticks_ms()))
        app.start_ble = lambda: self.started.append(("ble", app.board.ticks_ms()))
        self.task = asyncio.create_task(radio.run(app))
        return app

    async def stop(self):
        self.task.cancel()
        try:
            await self.task
        except asyncio.CancelledError:
            pass

    def kinds(self):
        return [k for k, t in self.started]

    def screen(self):
        return display.status_lines(self.app.state, self.app.cfg.has_battery)[1]

    async def test_fresh_board_boots_into_ble(self):
        app = self.start()
        self.assertTrue(await until(lambda: self.started))
        self.assertEqual(self.kinds(), ["ble"])
        self.assertEqual(app.settings.get("radio_mode"), "ble")
        self.assertEqual(app.state.radio_active, "ble")
        self.assertEqual(app.board.wlan_obj, None)  # the station is never switched on
        self.assertEqual(self.screen(), "BLE")
        await self.stop()

    async def test_wifi_connects_prints_ip_and_sets_hostname(self):
        app = self.start({"radio_mode": "wifi", "wifi_ssid": "Home", "wifi_password": "pw"})
        self.assertTrue(await until(lambda: self.started))
        self.assertEqual(self.kinds(), ["http"])
        wlan = app.board.wlan_obj
        self.assertEqual((wlan.ssid, wlan.key), ("Home", "pw"))
        self.assertEqual(app.board.hostname, "esp32-motor")
        self.assertEqual((app.state.radio_active, app.state.wifi_status, app.state.ip), ("wifi", "connected", "127.0.0.1"))
        self.assertTrue("WiFi connected, IP: 127.0.0.1" in app.logs)
        # printed when the station got it, not at the end of the 10 s window
        self.assertTrue(self.started[0][1] < WIFI_TIMEOUT_MS)
        self.assertEqual(self.screen(), "WiFi 127.0.0.1")
        await self.stop()

    async def test_hostname_setting(self):
        app = self.start({"radio_mode": "wifi", "wifi_ssid": "Home", "hostname": "rover-2"})
        self.assertTrue(await until(lambda: self.started))
        self.assertEqual(app.board.hostname, "rover-2")
        await self.stop()

    async def test_no_ip_after_10_s_falls_back_to_ble_for_this_boot(self):
        app = self.start({"radio_mode": "wifi", "wifi_ssid": "Home"}, wifi_fail=True)
        self.assertTrue(await until(lambda: self.started))
        kind, at = self.started[0]
        self.assertEqual(kind, "ble")
        self.assertTrue(at >= WIFI_TIMEOUT_MS, at)
        self.assertTrue(at < WIFI_TIMEOUT_MS + 1000, at)
        self.assertEqual((app.state.radio_active, app.state.wifi_status), ("ble-fallback", "failed"))
        self.assertEqual(app.settings.get("radio_mode"), "wifi")  # stored mode unchanged
        self.assertFalse(app.board.wlan_obj.active())
        self.assertTrue("wifi: no IP after 10 s" in app.logs)
        self.assertEqual(self.screen(), "BLE (no WiFi)")
        await self.stop()

    async def test_ip_just_before_the_timeout_is_wifi(self):
        def slow(wlan):
            wlan.connect_ms = WIFI_TIMEOUT_MS - 200

        self.start({"radio_mode": "wifi", "wifi_ssid": "Home"}, prepare=slow)
        self.assertTrue(await until(lambda: self.started))
        self.assertEqual(self.kinds(), ["http"])
        await self.stop()

    async def test_wifi_mode_without_credentials_falls_back_at_once(self):
        app = self.start({"radio_mode": "wifi"})
        self.assertTrue(await until(lambda: self.started))
        self.assertEqual(self.started, [("ble", 0)])
        self.assertEqual(app.state.radio_active, "ble-fallback")
        self.assertEqual(app.settings.get("radio_mode"), "wifi")
        self.assertTrue(any("no credentials" in x for x in app.logs))
        await self.stop()

    async def test_drop_after_boot_is_reported_and_recovered(self):
        app = self.start({"radio_mode": "wifi", "wifi_ssid": "Home"})
        self.assertTrue(await until(lambda: self.started))
        wlan = app.board.wlan_obj
        wlan.ip = "10.0.0.7"
        wlan.dropped = True
        wlan.fail = True  # the access point is gone for a while
        self.assertTrue(await until(lambda: app.state.wifi_status == "reconnecting"))
        self.assertTrue("wifi: connection lost, reconnecting" in app.logs)
        self.assertEqual((app.state.radio_active, app.state.ip), ("wifi", None))
        self.assertEqual(self.screen(), "WiFi lost")
        t_drop = app.board.ticks_ms()
        await until(lambda: app.board.ticks_ms() > t_drop + 3 * RETRY_MS)
        self.assertEqual(app.state.wifi_status, "reconnecting")
        wlan.fail = False  # back
        self.assertTrue(await until(lambda: app.state.wifi_status == "connected"))
        self.assertEqual(app.state.ip, "10.0.0.7")
        self.assertTrue("WiFi connected, IP: 10.0.0.7" in app.logs)
        self.assertEqual(self.kinds(), ["http"])  # no reboot, no second server
        self.assertEqual(app.board.resets, 0)
        await self.stop()

    async def test_connect_error_falls_back(self):
        def refuse(wlan):
            def connect(ssid, key=None):
                raise OSError("Wifi Internal Error")

            wlan.connect = connect

        app = self.start({"radio_mode": "wifi", "wifi_ssid": "Home"}, prepare=refuse)
        self.assertTrue(await until(lambda: self.started))
        self.assertEqual(self.kinds(), ["ble"])
        self.assertEqual(app.state.radio_active, "ble-fallback")
        self.assertTrue(any("connect failed" in x for x in app.logs))
        await self.stop()


class ModeSwitchTest(AsyncTestCase):
    async def test_stored_mode_and_reboot(self):
        app = make_app()
        app.start_ble = lambda: None  # BLE front end: tested with Bumble
        app.start_http = lambda: None
        task = asyncio.create_task(app.run())  # the real lifecycle
        self.assertTrue(await until(lambda: app.state.radio_active == "ble"))
        app.commands.set_radio_mode("wifi")  # serial `wi`
        self.assertTrue(await until(task.done))  # a reboot request ends the run
        self.assertEqual(app.exit_reason, "reboot")
        self.assertEqual(app.settings.get("radio_mode"), "wifi")
        app.shutdown("reboot")

        from esp32motor.app import App

        again = App(app.board, log=app.log)
        self.assertEqual(again.settings.get("radio_mode"), "wifi")
        self.assertEqual(again.state.radio_mode, "wifi")
        again.commands.set_radio_mode("ble", reboot=False)  # HTTP /radio/ble stores first
        self.assertEqual(App(app.board, log=app.log).settings.get("radio_mode"), "ble")
        again.shutdown("test")
