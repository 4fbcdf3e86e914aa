# The settings, WiFi, radio-mode and reboot commands: loaded by the first of
# them, through the Commands stubs.
from .. import cold, release
from ..errors import CommandError
from ..settings import SCHEMA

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
