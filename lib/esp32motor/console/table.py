# The console's verbs: one entry each in VERBS, which execute() looks up for
# every line, and the common verbs' functions. An entry, in the order `help`
# lists them:
#   name      the verb; in "st <id> pos" a word in <> stands for any word,
#             which the function gets first in its args
#   part      who has the function: "table" (this module) or one of the parts
#             console/st.py, setup.py, help.py, ota.py (loaded on first use);
#             None: the function itself, a verb from outside the package (the
#             simulator's `screen`, tools/simstart.py)
#   function  its name there; function(app, args) -> a line, lines, or a
#             coroutine giving them
#   fewest, most   how many words may follow the name (most None: any; both
#             None: the function checks them, saying something more useful)
#   usage     the words after the name, as errors and help print them
#   help      help's text (None: help does not list it)
#   secret    the first word shown as '*' while typed and kept out of the
#             history (0: none; the verb is word 0)
# A function turns words into command-layer calls and the result into text;
# values are validated only by the command layer.
from ..compat import const, settle
from ..errors import CommandError

NAME = const(0)
PART = const(1)
FUNCTION = const(2)
FEWEST = const(3)
MOST = const(4)
USAGE = const(5)
HELP = const(6)
SECRET = const(7)

_ST = "list | st scan [<from> <to>] | st all <id>=<pos> ... | st torque <0|1> | st <id> pos|torque|setid|ping|state ..."

VERBS = [
    ("help", "help", "run", 0, 1, "[<command>]", "list the commands", 0),
    ("status", "table", "status", 0, 0, "", "radio, IP, motors, servo, battery, ST", 0),
    ("wifi", "setup", "wifi", 1, None, "<ssid> [<password>]", "save WiFi; no password: open network", 2),
    ("wifi-forget", "setup", "wifi_forget", 0, 0, "", "erase the stored WiFi credentials", 0),
    ("wi", "setup", "wi", 0, 0, "", "store WiFi boot mode and reboot", 0),
    ("ble", "setup", "ble", 0, 0, "", "store BLE boot mode and reboot", 0),
    ("m", "table", "m", 1, 1, "<power>", "set all motors (-100..100)", 0),
    # ma..md check their words: a motor the build lacks says so first
    ("ma", "table", "ma", None, None, "<power>", "set motor A", 0),
    ("mb", "table", "mb", None, None, "<power>", "set motor B", 0),
    ("mc", "table", "mc", None, None, "<power>", "set motor C (four_motor)", 0),
    ("md", "table", "md", None, None, "<power>", "set motor D (four_motor)", 0),
    ("servo", "table", "servo", 1, 1, "<angle>", "set the PWM servo (0..180)", 0),
    ("battery", "table", "battery", 0, 0, "", "battery voltage and percentage", 0),
    ("config", "table", "config", 0, 0, "", "motor configuration of this build", 0),
    ("st list", "st", "list_ids", 0, 0, "", "rescan ids 1-20, print the ids", 0),
    ("st scan", "st", "scan", 0, 2, "[<from> <to>]", "rescan an id range (default 1-20)", 0),
    ("st all", "st", "move_all", 0, None, "<id>=<pos> ... [speed <s>] [acc <a>]", "move discovered servos together", 0),
    ("st torque", "st", "torque_all", 1, 1, "<0|1>", "torque off/on for all discovered", 0),
    ("st telemetry", "st", "telemetry", 0, None, "[<hz>|off] [ids <id>,...|all]",
     "state of servos at a rate (SYNC_READ)", 0),
    ("st <id> pos", "st", "move", 1, None, "<v> [speed <s>] [acc <a>]", "move one servo (0-4095)", 0),
    ("st <id> torque", "st", "torque", 1, 1, "<0|1>", "torque off/on for one servo", 0),
    ("st <id> setid", "st", "setid", 1, 1, "<new>", "change a servo's id, then rescan", 0),
    ("st <id> ping", "st", "ping", 0, 0, "", "ping one servo", 0),
    ("st <id> state", "st", "state", 0, 0, "", "position, load, voltage, temperature", 0),
    ("st", "st", "unknown", 0, None, _ST, None, 0),  # any other st line: says what is wrong
    ("bridge", "setup", "bridge", 1, 2, "usb [<baud>]", "servo bus to USB: the board as a bus adapter", 0),
    ("get", "setup", "get_setting", 0, 1, "[<name>]", "show the settings (secrets masked)", 0),
    ("set", "setup", "set_setting", 1, 2, "<name> [<value>]", "change a setting (no value: empty)", 2),
    ("reboot", "setup", "reboot", 0, 0, "", "restart the firmware", 0),
    ("factory-reset", "setup", "factory_reset", 0, 1, "[yes]", "every setting to its default (asks first)", 0),
    ("version", "table", "version", 0, 0, "", "the firmware version", 0),
    ("ota", "ota", "run", None, None, "status|rollback", "update status; rollback: back to before the last update", 0),
]


def entry(name):
    # The entry of that name, or None.
    for e in VERBS:
        if e[NAME] == name:
            return e
    return None


def usage(e):
    # An entry's usage as errors and help print it.
    return e[NAME] + " " + e[USAGE] if e[USAGE] else e[NAME]


def secret(verb):
    # The index of the first secret word of a line starting with verb, or -1.
    e = entry(verb)
    return e[SECRET] if e and e[SECRET] else -1


def find(words):
    # A line's words -> (entry, the words in <> of its name, the words after
    # it), or None; the first entry that matches wins.
    w0 = words[0]
    for e in VERBS:
        name = e[NAME]
        if not name.startswith(w0):
            continue
        pattern = name.split()
        n = len(pattern)
        if len(words) < n:
            continue
        held = []
        for i in range(n):
            p = pattern[i]
            if p[0] == "<":
                held.append(words[i])
            elif p != words[i]:
                break
        else:
            return e, held, words[n:]
    return None


def function(e):
    # The function an entry names; a part loads with the first of its verbs.
    part = e[PART]
    if part is None:
        return e[FUNCTION]
    if part == "table":
        return globals()[e[FUNCTION]]
    if part == "st":
        from . import st as m
    elif part == "setup":
        from . import setup as m
    elif part == "help":
        from . import help as m
    elif part == "ota":
        from . import ota as m
    else:
        raise ValueError(part)
    return getattr(m, e[FUNCTION])


def _count(args, fewest, most):
    if len(args) < fewest:
        raise CommandError("missing argument")
    if most is not None and len(args) > most:
        raise CommandError("too many arguments")


async def execute(app, line):
    # One line (bytes) -> list of answer lines.
    try:
        words = line.decode().split()
    except UnicodeError:
        return ["error: line is not valid UTF-8 text"]
    if not words:
        return []
    found = find(words)
    if found is None:
        return ["error: unknown command '%s' (try help)" % words[0]]
    e, held, args = found
    c = app.commands
    try:
        c.console_busy = True
        if e[FEWEST] is not None:
            _count(args, e[FEWEST], e[MOST])
        r = function(e)(app, held + args if held else args)
        c.console_busy = False  # what the coroutine does meanwhile, other fronts do too
        r = await settle(r)
    except CommandError as x:
        c.console_busy = False
        # The usage helps only with what was typed (400), not with a state
        # that refuses (409) or a servo that does not answer (502/504).
        if x.status != 400:
            return ["error: " + x.message]
        return ["error: %s (usage: %s)" % (x.message, usage(e))]
    except Exception as x:  # a fault (flash, bus) must not end the console
        c.console_busy = False
        return ["error: command failed (%s)" % x]
    return [r] if isinstance(r, str) else list(r)


# --- the common verbs -------------------------------------------------------

def status(app, args):
    # The same snapshot as GET /state.
    s = app.commands.snapshot()
    r = s["radio"]
    st = s["st"]
    v = s["servo"]["angle"]
    net = "wifi %s" % r["wifi"]
    if r["ip"]:
        net += ", IP " + r["ip"]
    m = "  motors:"
    for k in s["config"]["motors"]:
        m += " %s=%d" % (k, s["motors"][k])
    ids = " ".join(map(str, st["ids"])) if st["ids"] else "none"
    bus = {"c": "C module", "python": "Python"}.get(st["bus"], "unavailable")
    return [
        "status:",
        "  build: %s" % s["config"]["motor_mode"],
        "  radio: boot mode %s, active %s, %s" % (r["mode"], r["active"] or "none", net),
        m,
        "  servo: %s" % ("released" if v is None else v),
        "  battery: " + _battery(s["battery"]) + (", LOW: motors refused" if s["low_battery"] else ""),
        "  st3215: ids %s, bus %s" % (ids, bus),
        "  last stop: %s" % (s["last_stop"] or "none"),
        "  firmware: esp32motor %s%s" % (s["version"], " (on probation after an update)" if s["probation"] else ""),
    ]


def _battery(b):
    return "%s V (%d mV), %d%%" % (b["voltage"], b["voltage_mv"], b["percentage"])


def battery(app, args):
    return "battery: " + _battery(app.commands.battery())


def config(app, args):
    d = app.commands.config()
    return "config: %s, %d motors (%s)" % (d["motor_mode"], d["motor_count"], ", ".join(d["motors"]))


def version(app, args):
    return "version: " + app.commands.version()


def servo(app, args):
    return "servo: %d" % app.commands.set_servo(args[0])


def m(app, args):
    app.commands.set_all_motors(args[0], "console")
    st = app.state
    s = "motors:"
    for i, mid in enumerate(st.motor_ids):
        s += " %s=%d" % (mid, st.motors[i])
    return s


def _motor(app, mid, args):
    c = app.commands
    c.motor_index(mid)  # in two_motor, mc/md say why before the words are counted
    _count(args, 1, 1)
    return "motor %s: %d" % (mid, c.set_motor(mid, args[0], "console"))


def ma(app, args):
    return _motor(app, "a", args)


def mb(app, args):
    return _motor(app, "b", args)


def mc(app, args):
    return _motor(app, "c", args)


def md(app, args):
    return _motor(app, "d", args)
