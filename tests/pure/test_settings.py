# Settings store: atomic replace, power loss at every byte, corrupt stores.
import unittest

from esp32motor.errors import CommandError
from esp32motor.settings import Settings
from esp32motor.settings.text import from_text
from helpers import tempdir


class PowerLoss(Exception):
    pass


class CutSettings(Settings):
    # Loses power after `cut` bytes of the next file write.
    cut = None

    def write_file(self, path, text):
        if self.cut is None:
            return Settings.write_file(self, path, text)
        with open(path, "w") as f:
            f.write(text[: self.cut])
        raise PowerLoss()


class SettingsTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempdir()
        self.logs = []

    def open(self, cls=Settings):
        return cls(self.dir, log=self.logs.append)

    def test_defaults_and_persistence(self):
        s = self.open()
        self.assertEqual(s.get("radio_mode"), "ble")  # BLE on a fresh board
        self.assertEqual(s.get("hostname"), "esp32-motor")
        s.update({"wifi_ssid": "net", "wifi_password": "pw", "radio_mode": "wifi"})
        s2 = self.open()
        self.assertEqual((s2.get("wifi_ssid"), s2.get("wifi_password"), s2.get("radio_mode")), ("net", "pw", "wifi"))
        self.assertEqual(self.logs, [])

    def test_power_loss_at_every_byte(self):
        s = self.open(CutSettings)
        s.update({"wifi_ssid": "old-net", "wifi_password": "old-pass"})
        new = {"wifi_ssid": "new-network", "wifi_password": "new-password", "radio_mode": "wifi"}
        import json

        size = len(json.dumps(dict(s.stored, **new)))
        for cut in range(size + 1):
            s.cut = cut
            with self.assertRaises(PowerLoss):
                s.update(new)
            back = self.open()
            self.assertEqual(back.get("wifi_ssid"), "old-net", cut)
            self.assertEqual(back.get("wifi_password"), "old-pass", cut)
        s.cut = None
        s.update(new)
        self.assertEqual(self.open().get("wifi_ssid"), "new-network")

    def test_rename_lost_keeps_new_copy(self):
        # FAT path: old file removed, power lost before the rename.
        s = self.open()
        s.update({"wifi_ssid": "a"})
        s.write_file(s.tmp_path, '{"wifi_ssid": "b"}')
        import os

        os.remove(s.path)
        self.assertEqual(self.open().get("wifi_ssid"), "b")

    def test_corrupt_store_gives_defaults_once(self):
        s = self.open()
        for junk in ("{not json", "[1, 2]", "\xff\xfe", ""):
            with open(s.path, "w") as f:
                f.write(junk)
            self.logs.clear()
            s2 = self.open()
            self.assertEqual(s2.get("radio_mode"), "ble")
            self.assertEqual(len(self.logs), 1, junk)

    def test_invalid_values_dropped_on_load(self):
        s = self.open()
        with open(s.path, "w") as f:
            f.write('{"radio_mode": "lte", "wifi_ssid": "ok", "motor_timeout_ms": -5, "bogus": 1}')
        s2 = self.open()
        self.assertEqual((s2.get("radio_mode"), s2.get("wifi_ssid"), s2.get("motor_timeout_ms")), ("ble", "ok", 0))

    def test_update_all_or_nothing(self):
        s = self.open()
        with self.assertRaises(CommandError):
            s.update({"wifi_ssid": "fine", "radio_mode": "nope"})
        self.assertEqual(self.open().get("wifi_ssid"), "")
        self.assertEqual(s.get("wifi_ssid"), "")

    def test_secrets_masked(self):
        s = self.open()
        s.update({"wifi_password": "hunter22", "api_token": "tok"})
        pub = s.public()
        self.assertEqual(pub["wifi_password"], "********")
        self.assertEqual(pub["api_token"], "********")
        self.assertFalse("hunter22" in repr(pub))
        self.assertEqual(Settings(tempdir()).public()["wifi_password"], "")

    def test_from_text(self):
        self.assertEqual(from_text("motor_timeout_ms", "+500"), 500)
        self.assertEqual(from_text("ble_disconnect_stop", "0"), False)
        self.assertEqual(from_text("hostname", "robot-7"), "robot-7")
        for name, text in (
            ("motor_timeout_ms", "-1"),
            ("motor_timeout_ms", "1.5"),
            ("watchdog_s", "3601"),
            ("ble_disconnect_stop", "yes"),
            ("hostname", "Bad_Name"),
            ("hostname", "-x"),
            ("radio_mode", "lte"),
            ("nope", "1"),
            ("board", "{}"),
        ):
            with self.assertRaises(CommandError):
                from_text(name, text)

    def test_mqtt_settings(self):
        # off by default; the rules a broker's names need, each as its message
        s = Settings(tempdir())
        self.assertEqual([s.get(k) for k in ("mqtt_host", "mqtt_port", "mqtt_discovery", "mqtt_telemetry_ms")],
                         ["", 1883, True, 10000])
        self.assertEqual(from_text("mqtt_port", "8883"), 8883)
        self.assertEqual(from_text("mqtt_client_id", "Robot_7-a"), "Robot_7-a")
        self.assertEqual(from_text("mqtt_base", "site/lab/robot7"), "site/lab/robot7")
        self.assertEqual(from_text("mqtt_base", ""), "")  # empty: the default
        for name, text, message in (
            ("mqtt_port", "0", "mqtt_port must be between 1 and 65535"),
            ("mqtt_port", "65536", "mqtt_port must be between 1 and 65535"),
            ("mqtt_client_id", "a/b", "mqtt_client_id must be at most 64 characters of A-Z, a-z, 0-9, '-' and '_'"),
            ("mqtt_client_id", "a+", "mqtt_client_id must be at most 64 characters of A-Z, a-z, 0-9, '-' and '_'"),
            ("mqtt_base", "a/#", "mqtt_base must be a topic of at most 96 bytes without '+', '#' or empty levels"),
            ("mqtt_base", "a/+/b", "mqtt_base must be a topic of at most 96 bytes without '+', '#' or empty levels"),
            ("mqtt_base", "/a", "mqtt_base must be a topic of at most 96 bytes without '+', '#' or empty levels"),
            ("mqtt_base", "a//b", "mqtt_base must be a topic of at most 96 bytes without '+', '#' or empty levels"),
            ("mqtt_base", "a/", "mqtt_base must be a topic of at most 96 bytes without '+', '#' or empty levels"),
            ("mqtt_discovery", "2", "mqtt_discovery must be 0 or 1"),
        ):
            with self.assertRaises(CommandError) as cm:
                from_text(name, text)
            self.assertEqual(cm.exception.message, message)
        s.update({"mqtt_password": "s3cret"})
        self.assertEqual(s.public()["mqtt_password"], "********")
