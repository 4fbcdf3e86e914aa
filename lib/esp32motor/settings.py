# Settings in flash: one JSON file replaced atomically (write a temporary file,
# then rename), so a write cut at any byte leaves the old or the new settings.
import json
import os

from .errors import CommandError
from .parse import parse_int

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
SECRETS = ("wifi_password", "api_token")
_MASK = "********"
_HOST_CHARS = "abcdefghijklmnopqrstuvwxyz0123456789-"


def _check(name, value):
    # Returns the value if valid for `name`, else raises CommandError.
    if name not in SCHEMA:
        raise CommandError("Unknown setting '%s'" % name)
    default, kind, arg = SCHEMA[name]
    ok = False
    if kind == "bytes":
        ok = isinstance(value, str) and len(value.encode()) <= arg
    elif kind == "choice":
        ok = value in arg
    elif kind == "int":
        ok = isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= arg
    elif kind == "bool":
        ok = value is True or value is False
    elif kind == "dict":
        ok = value is None or isinstance(value, dict)
    elif kind == "hostname":
        ok = (
            isinstance(value, str)
            and 0 < len(value) <= arg
            and value[0] != "-"
            and value[-1] != "-"
            and all(c in _HOST_CHARS for c in value)
        )
    if not ok:
        raise CommandError(describe(name))
    return value


def describe(name):
    # The client-facing rule for a setting, used as its error message.
    default, kind, arg = SCHEMA[name]
    if kind == "bytes":
        return "%s must be at most %d bytes" % (name, arg)
    if kind == "choice":
        return "%s must be one of: %s" % (name, ", ".join(a for a in arg if a))
    if kind == "int":
        return "%s must be between 0 and %d" % (name, arg)
    if kind == "bool":
        return "%s must be 0 or 1" % name
    if kind == "hostname":
        return "%s must be 1-%d characters of a-z, 0-9 and '-'" % (name, arg)
    return "%s has an invalid value" % name


def from_text(name, text):
    # Console and HTTP give text; turn it into the setting's type, then check.
    if name not in SCHEMA:
        raise CommandError("Unknown setting '%s'" % name)
    kind = SCHEMA[name][1]
    if kind == "int":
        value = parse_int(text, "u32")
        if value is None:
            raise CommandError(describe(name))
    elif kind == "bool":
        if text in ("1", "true", "on"):
            value = True
        elif text in ("0", "false", "off"):
            value = False
        else:
            raise CommandError(describe(name))
    elif kind == "dict":
        raise CommandError("%s is set by the build or deploy tool" % name)
    else:
        value = text
    return _check(name, value)


class Settings:
    FILE = "settings.json"

    def __init__(self, folder, log=print, defaults=None):
        self._defaults = defaults or {}  # a board's factory defaults
        self.path = folder.rstrip("/") + "/" + self.FILE
        self._tmp = self.path + ".tmp"
        self._log = log
        self._values = {}
        self.load()

    def load(self):
        values = self._read(self.path)
        if values is None:
            # A rename that could not replace the file leaves only the new one.
            values = self._read(self._tmp)
        if values is None:
            values = {}
            if self._exists(self.path) or self._exists(self._tmp):
                self._log("settings: store unreadable, using defaults")
        clean = {}
        for name, v in values.items():
            try:
                clean[name] = _check(name, v)
            except CommandError:
                self._log("settings: ignoring invalid " + name)
        self._values = clean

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
            new[name] = _check(name, v)
        self._write(new)
        self._values = new

    def public(self):
        # Every setting, secrets masked when set.
        out = {}
        for name in SCHEMA:
            v = self.get(name)
            if name in SECRETS and v:
                v = _MASK
            out[name] = v
        return out

    def _read(self, path):
        try:
            with open(path) as f:
                data = json.loads(f.read())
        except (OSError, ValueError):
            return None
        if not isinstance(data, dict):
            return None
        return data

    def _exists(self, path):
        try:
            os.stat(path)
            return True
        except OSError:
            return False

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
