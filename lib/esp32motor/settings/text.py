# The settings as the store and the commands see them: read and checked,
# parsed from text, checked with each rule as a message, written, secrets masked.
# Loaded by the read at boot (load), each change or show: the Settings stubs
# (update, public, reset) and the settings commands (from_text, shown, SECRETS).
import json
import os

from ..errors import CommandError
from ..parse import id_list, parse_int
from . import SCHEMA

_ID_CHARS = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_"


def valid(name, value):
    # True if `value` is a valid value of the setting `name`.
    if name not in SCHEMA:
        return False
    default, rule = SCHEMA[name]
    if rule is bool:
        return value is True or value is False
    if rule is dict:
        return value is None or isinstance(value, dict)
    if isinstance(rule, tuple):
        return value in rule
    if isinstance(default, int):
        lo = 1 if name == "mqtt_port" else 0
        return isinstance(value, int) and not isinstance(value, bool) and lo <= value <= rule
    if not isinstance(value, str):
        return False
    if name == "st_telemetry_ids":
        return len(value) <= rule and id_list(value) is not None
    if name == "mqtt_client_id":  # it names topics: no '/', '+' or '#'
        return len(value) <= rule and not value.strip(_ID_CHARS)
    if name == "mqtt_base":  # a topic prefix: no wildcard, no empty level
        return (len(value.encode()) <= rule and "+" not in value and "#" not in value
                and (not value or "//" not in "/" + value + "/"))
    if name == "hostname":  # 1-32 characters of a-z, 0-9 and '-', not at either end
        return (0 < len(value) <= rule and value[0] != "-" and value[-1] != "-"
                and not value.strip("abcdefghijklmnopqrstuvwxyz0123456789-"))
    return len(value.encode()) <= rule


def load(self, log):
    # The store's values (Settings()): a rename that could not replace the
    # file leaves only the new one; an invalid value is left out, logged.
    path, tmp = self.path, self.tmp_path
    for name in (path, tmp):
        try:
            with open(name) as f:
                values = json.loads(f.read())
        except (OSError, ValueError):
            values = None
        if isinstance(values, dict):
            break
    else:
        values = {}
        for name in (path, tmp):
            try:
                os.stat(name)
            except OSError:
                continue
            log("settings: store unreadable, using defaults")
            break
    clean = {}
    for name, v in values.items():
        if valid(name, v):
            clean[name] = v
        else:
            log("settings: ignoring invalid " + name)
    return clean


SECRETS = ("wifi_password", "api_token", "ota_key", "mqtt_password")
_MASK = "********"


def describe(name):
    # The client-facing rule for a setting, used as its error message.
    default, rule = SCHEMA[name]
    if rule is bool:
        return "%s must be 0 or 1" % name
    if rule is dict:
        return "%s has an invalid value" % name
    if isinstance(rule, tuple):
        return "%s must be one of: %s" % (name, ", ".join(a for a in rule if a))
    if isinstance(default, int):
        return "%s must be between %d and %d" % (name, 1 if name == "mqtt_port" else 0, rule)
    if name == "mqtt_client_id":
        return "%s must be at most %d characters of A-Z, a-z, 0-9, '-' and '_'" % (name, rule)
    if name == "mqtt_base":
        return "%s must be a topic of at most %d bytes without '+', '#' or empty levels" % (name, rule)
    if name == "hostname":
        return "%s must be 1-%d characters of a-z, 0-9 and '-'" % (name, rule)
    if name == "st_telemetry_ids":
        return "%s must be ST3215 ids 1-253 separated by commas, each once (empty: every discovered servo)" % name
    return "%s must be at most %d bytes" % (name, rule)


def reject(name):
    # Raises the CommandError for an invalid value of `name`.
    if name not in SCHEMA:
        raise CommandError("Unknown setting '%s'" % name)
    raise CommandError(describe(name))


def from_text(name, text):
    # Console and HTTP give text; turn it into the setting's type, then check.
    if name not in SCHEMA:
        reject(name)
    default, rule = SCHEMA[name]
    value = text
    if rule is dict:
        raise CommandError("%s is set by the build or deploy tool" % name)
    if rule is bool:
        value = True if text in ("1", "true", "on") else False if text in ("0", "false", "off") else None
    elif isinstance(default, int) and not isinstance(rule, tuple):
        value = parse_int(text, "u32")
    if not valid(name, value):
        reject(name)
    return value


def shown(name, v):
    # A value as the console and the log print it: 0/1, JSON for the board
    # overrides, secrets masked.
    if name in SECRETS and v:
        return _MASK
    if v is True or v is False:
        return "1" if v else "0"
    if isinstance(v, dict) or v is None:
        return json.dumps(v)
    return str(v)


def public(self):
    # Every setting, secrets masked when set.
    out = {}
    for name in SCHEMA:
        v = self.get(name)
        if name in SECRETS and v:
            v = _MASK
        out[name] = v
    return out


def update(self, values):
    # All or nothing: validate every value, write, then take them.
    new = dict(self.stored)
    for name, v in values.items():
        if not valid(name, v):
            reject(name)
        new[name] = v
    _write(self, new)


def reset(self, keep):
    # Every setting back to its default (the board's, if it has one) but the
    # stored ones named in keep, in one write; -> the names kept.
    kept = {}
    for name in keep:
        if name in self.stored:
            kept[name] = self.stored[name]
    _write(self, kept)
    return sorted(kept)


def _write(self, new):
    self.write_file(self.tmp_path, json.dumps(new))
    try:
        os.rename(self.tmp_path, self.path)
    except OSError:
        # FAT cannot rename over a file; loading falls back to the tmp copy.
        os.remove(self.path)
        os.rename(self.tmp_path, self.path)
    self.stored = new
