# The console's setup verbs (wifi, wifi-forget, wi, ble, get, set, reboot,
# factory-reset, bridge), loaded for each such line and released after it;
# table.py has their entries (usage, how many words).
from .. import release
from ..commands import AT_BOOT
from ..errors import CommandError

_TEXT = "esp32motor.settings.text"  # settings' cold part: how a value is shown


def wifi(app, args):
    if len(args) > 2:
        raise CommandError("SSID and password cannot contain spaces here; use the BLE WiFi Config characteristic")
    ssid = app.commands.set_wifi(args[0], args[1] if len(args) > 1 else "")
    return "wifi: credentials saved for '%s'%s; wi connects" % (ssid, "" if len(args) > 1 else " (open network)")


def wifi_forget(app, args):
    had = app.settings.get("wifi_ssid")
    app.commands.forget_wifi()
    if not had:
        return "wifi: no credentials were stored"
    return "wifi: credentials for '%s' erased%s" % (
        had, "; the next boot has none (BLE fallback)" if app.settings.get("radio_mode") == "wifi" else "")


def wi(app, args):
    note = ""
    if not app.settings.get("wifi_ssid"):
        note = " (no WiFi credentials stored: that boot falls back to BLE at once)"
    return _radio(app, "wifi", note)


def ble(app, args):
    return _radio(app, "ble", "")


def _radio(app, mode, note):
    app.commands.set_radio_mode(mode)
    return "radio: %s boot mode stored, rebooting%s" % (mode, note)


def _shown(pub, names, indent):
    # "name = value" for each name, secrets masked; settings/text.py is
    # released again after, as its own stubs do.
    from ..settings.text import shown

    try:
        return ["%s%s = %s" % (indent, k, shown(k, pub[k])) for k in names]
    finally:
        release(_TEXT)


def get_setting(app, args):
    pub = app.commands.get_settings(args[0] if args else None)
    if args:
        return _shown(pub, sorted(pub), "")
    return ["settings:"] + _shown(pub, sorted(pub), "  ")


def set_setting(app, args):
    # No value sets the empty text (clears api_token, for example).
    k = args[0]
    pub = app.commands.set_setting(k, args[1] if len(args) > 1 else "")
    return "settings: %s%s" % (_shown(pub, (k,), "")[0], " (takes effect after reboot)" if k in AT_BOOT else "")


def reboot(app, args):
    app.commands.reboot("console")
    return "rebooting"


def factory_reset(app, args):
    if not args:
        return ("factory-reset: erases every setting (WiFi credentials, API token, radio mode, timeouts, ...); "
                "the firmware and motor_mode/board stay. To do it: factory-reset yes")
    if args[0] != "yes":
        raise CommandError("confirm with: factory-reset yes")
    kept = app.commands.factory_reset(app.boot)
    return "factory-reset: every setting is back to its default%s, rebooting" % (
        (" (kept " + ", ".join(kept) + ")") if kept else "")


async def bridge(app, args):
    # bridge usb [<baud>]: the confirmation line, then the console task hands
    # its byte stream to the bridge (app.bridge_usb, see session.py) until it ends.
    if args[0] != "usb":
        raise CommandError("unknown bridge '%s' (the TCP bridge is the setting bridge_port)" % args[0])
    baud = await app.bridge_usb(args[1] if len(args) > 1 else None)
    return ("bridge: servo bus on USB at %d baud, motors stopped; the console is gone until a reset, "
            "the BOOT button or a held break" % baud)
