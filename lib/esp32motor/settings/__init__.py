# Settings in flash: one JSON file replaced atomically (write a temporary file,
# then rename), so a write cut at any byte leaves the old or the new settings.
# This face holds the schema and the values read. Part:
#   text.py  reading the store and checking each value (the rules: valid),
#            changing and showing them: update, public and reset (through the
#            Settings stubs), the settings commands' text parsing, the rules as
#            messages, the secrets' mask; loaded by the read at boot and by
#            each change or show, then released (esp32motor.cold)
from .. import cold

_TEXT = "esp32motor.settings.text"  # cold: released after each call

# name: (default, rule). The rule is what a value must be: a type (bool,
# or dict or None), a tuple of choices, or a maximum: of a number when the
# default is one, else of a text's UTF-8 length in bytes ("hostname" also
# keeps to the hostname characters). Secrets are never printed or returned.
SCHEMA = {
    "wifi_ssid": ("", 32),
    "wifi_password": ("", 64),
    "radio_mode": ("ble", ("ble", "wifi")),
    "motor_mode": ("", ("", "four_motor", "two_motor")),
    "board": (None, dict),
    "hostname": ("esp32-motor", 32),
    "motor_timeout_ms": (0, 600000),
    "ble_disconnect_stop": (True, bool),
    "low_battery_mv": (9600, 20000),
    "api_token": ("", 64),
    "ota_key": ("", 64),  # signs over-the-air updates (ota/format.py); empty = updates off
    "watchdog_s": (0, 3600),
    "st_telemetry_ms": (250, 60000),  # ST3215 sync-read period, 0 = off
    "st_telemetry_ids": ("", 192),    # "1,2,5": the servos it reads; "" every discovered one
    "bridge_port": (0, 65535),        # TCP servo-bus bridge, 0 = off
    # MQTT (mqtt.py): off while mqtt_host is empty; empty client id and base
    # mean <hostname>-<chip id> and esp32motor/<client id>
    "mqtt_host": ("", 64),
    "mqtt_port": (1883, 65535),
    "mqtt_user": ("", 64),
    "mqtt_password": ("", 64),
    "mqtt_client_id": ("", 64),
    "mqtt_base": ("", 96),
    "mqtt_discovery": (True, bool),
    "mqtt_telemetry_ms": (10000, 600000),  # state republished this often, 0 = on change only
}


class Settings:
    def __init__(self, folder, log=print, defaults=None):
        self._defaults = defaults or ()  # a board's factory defaults
        self.path = path = folder.rstrip("/") + "/settings.json"
        self.tmp_path = path + ".tmp"
        # what the store holds, without defaults (each value checked: text.py's load)
        self.stored = cold(_TEXT, "load", self, log)

    def get(self, name):
        if name in self.stored:
            return self.stored[name]
        if name in self._defaults:
            return self._defaults[name]
        return SCHEMA[name][0]

    def write_file(self, path, text):
        # The one place the store's bytes are written (tests cut it short).
        with open(path, "w") as f:
            f.write(text)

    # --- on demand: settings/text.py ---------------------------------------
    def update(self, values):
        # {name: value}: all valid, then one atomic write; else nothing changes.
        return cold(_TEXT, "update", self, values)

    def public(self):
        # Every setting, secrets masked when set.
        return cold(_TEXT, "public", self)

    def reset(self, keep):
        # Every setting back to its default but those named in keep; -> their names.
        return cold(_TEXT, "reset", self, keep)
