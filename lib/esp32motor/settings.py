# Settings in flash: one JSON file replaced atomically (write a temporary file,
# then rename), so a write cut at any byte leaves the old or the new settings.
# The settings commands' text parsing, rules and secrets masking are in
# settings_text, loaded on first use (this module's __getattr__).
import json
import os

# name: (default, kind, arg). Secrets are never printed or returned.
SCHEMA = {
    "wifi_ssid": ("", "bytes", 32),
    "wifi_password": ("", "bytes", 64),
    "radio_mode": ("ble", "choice", ("ble", "wifi")),
    "motor_mode": ("", "choice", ("", "four_motor", "two_motor")),
    "board": (None, "dict", None),
    "hostname": ("esp32-motor", "hostname", 32),
    "motor_timeout_ms": (0, "int", 600000),
    "ble_disconnect_stop": (True, "bool", None),
    "low_battery_mv": (9600, "int", 20000),
    "api_token": ("", "bytes", 64),
    "watchdog_s": (0, "int", 3600),
    "st_telemetry_ms": (250, "int", 60000),  # ST3215 sync-read period, 0 = off
}


def __getattr__(name):
    # loaded on first use: from_text, describe, SECRETS, ... (settings_text,
    # ~1.5 KiB of heap), which only the settings commands need
    from . import settings_text

    return getattr(settings_text, name)


def valid(name, value):
    # True if `value` is a valid value of the setting `name`.
    if name not in SCHEMA:
        return False
    kind, arg = SCHEMA[name][1:]
    if kind == "bytes":
        return isinstance(value, str) and len(value.encode()) <= arg
    if kind == "choice":
        return value in arg
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= arg
    if kind == "bool":
        return value is True or value is False
    if kind == "dict":
        return value is None or isinstance(value, dict)
    # a hostname: 1-arg characters of a-z, 0-9 and '-', not at either end
    return (isinstance(value, str) and 0 < len(value) <= arg and value[0] != "-" and value[-1] != "-"
            and not value.strip("abcdefghijklmnopqrstuvwxyz0123456789-"))


def _read(path):
    try:
        with open(path) as f:
            data = json.loads(f.read())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


class Settings:
    FILE = "settings.json"

    def __init__(self, folder, log=print, defaults=None):
        self._defaults = defaults or {}  # a board's factory defaults
        self.path = folder.rstrip("/") + "/" + self.FILE
        self._tmp = self.path + ".tmp"
        self._log = log
        self.load()

    def load(self):
        values = _read(self.path)
        if values is None:
            # A rename that could not replace the file leaves only the new one.
            values = _read(self._tmp)
        if values is None:
            values = {}
            for p in (self.path, self._tmp):
                try:
                    os.stat(p)
                except OSError:
                    continue
                self._log("settings: store unreadable, using defaults")
                break
        self._values = clean = {}
        for name, v in values.items():
            if valid(name, v):
                clean[name] = v
            else:
                self._log("settings: ignoring invalid " + name)

    def get(self, name):
        if name in self._values:
            return self._values[name]
        if name in self._defaults:
            return self._defaults[name]
        return SCHEMA[name][0]

    def update(self, values):
        # All or nothing: validate every value, write, then take them.
        new = dict(self._values)
        for name, v in values.items():
            if not valid(name, v):
                # loaded on first use: the error's text
                from .settings_text import reject

                reject(name)
            new[name] = v
        self._write(new)
        self._values = new

    def public(self):
        # loaded on first use: only the settings commands show every setting
        from .settings_text import public

        return public(self)

    def _write(self, values):
        self._write_file(self._tmp, json.dumps(values))
        try:
            os.rename(self._tmp, self.path)
        except OSError:
            # FAT cannot rename over a file; load() falls back to the tmp copy.
            os.remove(self.path)
            os.rename(self._tmp, self.path)

    def _write_file(self, path, text):
        with open(path, "w") as f:
            f.write(text)
