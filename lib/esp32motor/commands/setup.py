# The settings, WiFi, radio-mode and reboot commands, a servo's new id and
# telemetry's settings: loaded for each, through the Commands stubs
# (cold: released after the call).
from .. import cold, release
from ..errors import CommandError
from ..parse import id_list
from ..settings import SCHEMA
from . import number, st_id

_TEXT = "esp32motor.settings.text"  # a cold part: loaded by set_settings, released after it

# Settings with a command of their own, whose rules (an SSID of 1-32 bytes, a
# reboot into the new radio mode) must not be bypassed by `set`.
OWN_COMMAND = {
    "wifi_ssid": "wifi <ssid> <password>",
    "wifi_password": "wifi <ssid> <password>",
    "radio_mode": "wi / ble",
    "motor_mode": "the deploy tool (tools/deploy.py --motors)",
}


def get_settings(self, name=None):
    # Every setting (or one), secrets masked.
    pub = self.settings.public()
    if name is None:
        return pub
    if name not in pub:
        raise CommandError("Unknown setting '%s'" % name)
    return {name: pub[name]}


def set_settings(self, texts):
    # {name: text} from the console or HTTP: all valid, then one write.
    from ..settings.text import from_text, shown

    try:
        return _set_settings(self, texts, from_text, shown)
    finally:
        release(_TEXT)


def _set_settings(self, texts, from_text, shown):
    values = {}
    for name, text in texts.items():
        if name in OWN_COMMAND:
            raise CommandError("%s is set with: %s" % (name, OWN_COMMAND[name]))
        values[name] = from_text(name, text)
    if not values:
        raise CommandError("No setting given")
    token = self.settings.get("api_token")
    self.settings.update(values)
    if not self.console_busy:  # the console's answer says the same
        for name in values:
            self.log("settings: %s = %s" % (name, shown(name, values[name])))
    self.state.notify("settings")
    if self.settings.get("api_token") != token:
        self.state.notify("api_token")  # open WebSockets close (ws.Hub)
    return get_settings(self)


def set_wifi(self, ssid, password=""):
    # ssid/password as str (console) or bytes (BLE); limits in bytes.
    ssid = _text(ssid, "SSID")
    password = _text(password, "Password")
    n, most = len(ssid.encode()), SCHEMA["wifi_ssid"][1]
    if n < 1 or n > most:
        raise CommandError("SSID must be 1-%d bytes" % most)
    most = SCHEMA["wifi_password"][1]
    if len(password.encode()) > most:
        raise CommandError("Password must be at most %d bytes" % most)
    self.settings.update({"wifi_ssid": ssid, "wifi_password": password})
    if not self.console_busy:  # the console's answer says the same
        self.log("wifi: credentials saved for '%s'" % ssid)
    self.flash("WiFi Saved!")
    return ssid


def forget_wifi(self):
    # The stored credentials erased; the connection of this boot stays.
    self.settings.update({"wifi_ssid": "", "wifi_password": ""})
    self.state.notify("settings")


def factory_reset(self, boot=None):
    # Every setting back to its default, then a reboot (commands/factory.py).
    kept = cold("esp32motor.commands.factory", "reset", self.settings, boot)
    self.log("settings: factory reset%s" % ((" (kept " + ", ".join(kept) + ")") if kept else ""))
    self.state.notify("settings")
    self.reboot("factory reset")
    return kept


def set_radio_mode(self, mode, reboot=True):
    if mode not in ("ble", "wifi"):
        raise CommandError("Radio mode must be ble or wifi")
    self.settings.update({"radio_mode": mode})
    self.state.radio_mode = mode
    self.state.notify("radio")
    if reboot:
        self.reboot("radio mode " + mode)
    return mode


def reboot(self, why="requested"):
    self.log("rebooting: " + why)
    if self.reboot_hook:
        self.reboot_hook(why)


def flash(self, message):
    self.state.flash_message = message
    self.state.notify("flash")


def _text(value, what):
    if isinstance(value, (bytes, bytearray)):
        try:
            return bytes(value).decode()
        except UnicodeError:
            raise CommandError(what + " must be valid UTF-8")
    if not isinstance(value, str):
        raise CommandError(what + " must be text")
    return value


async def st_setid(self, sid, new):
    # A servo's new id, then a scan: the discovered list has it.
    sid = st_id(sid)
    new = number(new, "u8", 1, 253, "New ST3215 id")
    if new == sid:
        raise CommandError("New ST3215 id must differ from the current one")
    await self.st_driver().set_id(sid, new)
    self.log("st: id %d is now %d" % (sid, new))
    found = await self.st_scan()
    if new not in found:  # outside the default range, but it answered
        found = sorted(found + [new])
        self.state.st_ids = found
        self.state.notify("st_ids")
    return found


def st_telemetry(self, hz=None, ids=None, ms=None):
    # Telemetry's rate (hz, or its period in ms; 0 = off) and the servos it
    # reads (ids: "1,2,5" or a list, "all" or "" for every discovered one),
    # stored (st_telemetry_ms, st_telemetry_ids) and applied at the next
    # cycle. Nothing given: what it does now. The rate is a ceiling: hz
    # becomes the period in whole ms that does not exceed it, and a rate the
    # wire cannot carry runs as fast as it can (max_hz in the answer).
    new = {}
    if hz is not None and ms is not None:
        raise CommandError("Give hz or ms, not both")
    if hz is not None:
        hz = number(hz, "u16", 0, 1000, "Telemetry rate (hz)")
        new["st_telemetry_ms"] = (1000 + hz - 1) // hz if hz else 0
    elif ms is not None:
        new["st_telemetry_ms"] = number(ms, "u16", 0, 60000, "Telemetry period (ms)")
    if ids is not None:
        if isinstance(ids, list):
            got = []
            for i in ids:
                i = st_id(i)
                if i in got:
                    raise CommandError("ST3215 id %d given twice" % i)
                got.append(i)
        else:
            got = [] if ids == "all" else id_list(ids)
            if got is None:
                raise CommandError("ids must be ST3215 ids 1-253 separated by commas, each once, or all")
        for i in got:
            if i not in self.state.st_ids:
                raise CommandError("ST3215 id %d is not discovered (scan first)" % i, 409)
        new["st_telemetry_ids"] = ",".join([str(i) for i in got])
    if new:
        self.st_driver()
        self.settings.update(new)
        ms = self.settings.get("st_telemetry_ms")
        self.log("st: telemetry every %d ms for %s" % (ms, self.settings.get("st_telemetry_ids") or
                                                        "every discovered servo") if ms else "st: telemetry off")
        self.state.notify("settings")
    return self.st_poll()
