# The console's `help`, loaded with the first `help` typed and released after
# it: the verb table's usages (table.py) with each verb's text, every verb or one.
from ..errors import CommandError

# Each verb's help text, by its name in table.VERBS (the st catch-all has
# none: help does not list it).
TEXT = {
    "help": "list the commands",
    "status": "radio, IP, motors, servo, battery, ST",
    "wifi": "save WiFi; no password: open network",
    "wifi-forget": "erase the stored WiFi credentials",
    "wi": "store WiFi boot mode and reboot",
    "ble": "store BLE boot mode and reboot",
    "m": "set all motors (-100..100)",
    "ma": "set motor A",
    "mb": "set motor B",
    "mc": "set motor C (four_motor)",
    "md": "set motor D (four_motor)",
    "servo": "set the PWM servo (0..180)",
    "battery": "battery voltage and percentage",
    "config": "motor configuration of this build",
    "st list": "rescan ids 1-20, print the ids",
    "st scan": "rescan an id range (default 1-20)",
    "st all": "move discovered servos together",
    "st torque": "torque off/on for all discovered",
    "st telemetry": "state of servos at a rate (SYNC_READ)",
    "st <id> pos": "move one servo (0-4095)",
    "st <id> torque": "torque off/on for one servo",
    "st <id> setid": "change a servo's id, then rescan",
    "st <id> ping": "ping one servo",
    "st <id> state": "position, load, voltage, temperature",
    "bridge": "servo bus to USB: the board as a bus adapter",
    "get": "show the settings (secrets masked)",
    "set": "change a setting (no value: empty)",
    "reboot": "restart the firmware",
    "factory-reset": "every setting to its default (asks first)",
    "version": "the firmware version",
    "ota": "update status; rollback: back to before the last update",
}


def run(app, args):
    # help: every verb; help <name>: that one (help st: each st verb).
    from . import table  # loaded already: it runs this

    one = args[0] if args else None
    if one and table.entry(one) is None:
        raise CommandError("unknown command '%s'" % one)
    out = [] if one else ["commands:"]
    for e in table.entries():
        name = e[table.NAME]
        t = e[table.HELP] or TEXT.get(name)  # an OUTSIDE verb brings its own
        if t is None:
            continue
        u = table.usage(e)
        if not one:
            out.append("  %-38s %s" % (u, t))
        elif name == one:
            out.append("%s  %s" % (u, t))
        elif name.split()[0] == one:
            out.append("%-38s %s" % (u, t))
    return out
