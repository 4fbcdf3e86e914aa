# The console's command table: name -> (handler, usage, help). A handler
# turns words into command-layer calls and the result into one line (or a
# short block); values are validated only by the command layer.
# Extend with add(); a later `set`/`get` plugs in the same way.
from .errors import CommandError

_ST = "st list | st scan [<from> <to>] | st all <id>=<pos> ... | st torque <0|1> | st <id> pos|torque|setid|ping|state ..."


class Usage(CommandError):
    # Wrong number or shape of words; the usage follows in the answer.
    pass


def _n(args, lo, hi=None):
    # Exactly lo..hi words after the command.
    if hi is None:
        hi = lo
    if len(args) < lo:
        raise Usage("missing argument")
    if len(args) > hi:
        raise Usage("too many arguments")


def _options(words, names):
    # "speed 100 acc 50" -> {"speed": "100", "acc": "50"} (text: the
    # command layer parses it).
    out = {}
    i = 0
    while i < len(words):
        w = words[i]
        if w not in names:
            raise Usage("unexpected '%s'" % w)
        if w in out:
            raise Usage("%s given twice" % w)
        if i + 1 >= len(words):
            raise Usage("missing value after %s" % w)
        out[w] = words[i + 1]
        i += 2
    return out


def _ids(ids):
    return " ".join(str(i) for i in ids) if ids else "none"


def _sa(r):
    return "speed %d, acc %d" % (r["speed"], r["acc"])


# --- radio and WiFi -------------------------------------------------------
def _wifi(app, args):
    if len(args) > 2:
        raise Usage("SSID and password cannot contain spaces here; use the BLE WiFi Config characteristic")
    _n(args, 1, 2)
    ssid = app.commands.set_wifi(args[0], args[1] if len(args) > 1 else "")
    kind = "" if len(args) > 1 else " (open network)"
    return "wifi: credentials saved for '%s'%s; wi connects" % (ssid, kind)


def _radio(mode):
    def handler(app, args):
        _n(args, 0)
        note = ""
        if mode == "wifi" and not app.settings.get("wifi_ssid"):
            note = " (no WiFi credentials stored: BLE fallback after 10 s)"
        app.commands.set_radio_mode(mode)
        return "radio: %s boot mode stored, rebooting%s" % (mode, note)

    return handler


# --- motors, servo, battery ------------------------------------------------
def _motor_line(app):
    st = app.state
    return " ".join("%s=%d" % (m, st.motors[i]) for i, m in enumerate(st.motor_ids))


def _m(app, args):
    _n(args, 1)
    app.commands.set_all_motors(args[0])
    return "motors: " + _motor_line(app)


def _motor(mid):
    def handler(app, args):
        app.commands.motor_index(mid)  # in two_motor, mc/md say why first
        _n(args, 1)
        return "motor %s: %d" % (mid, app.commands.set_motor(mid, args[0]))

    return handler


def _servo(app, args):
    _n(args, 1)
    return "servo: %d" % app.commands.set_servo(args[0])


def _battery_line(b):
    return "%s V (%d mV), %d%%" % (b["voltage"], b["voltage_mv"], b["percentage"])


def _battery(app, args):
    _n(args, 0)
    return "battery: " + _battery_line(app.commands.battery())


def _config(app, args):
    _n(args, 0)
    c = app.commands.config()
    return "config: %s, %d motors (%s)" % (c["motor_mode"], c["motor_count"], ", ".join(c["motors"]))


def _reboot(app, args):
    _n(args, 0)
    app.commands.reboot("console")
    return "rebooting"


def _status(app, args):
    _n(args, 0)
    s = app.commands.snapshot()  # the same snapshot as GET /state
    r = s["radio"]
    st = s["st"]
    servo = s["servo"]["angle"]
    net = "wifi %s" % r["wifi"]
    if r["ip"]:
        net += ", IP " + r["ip"]
    return [
        "status:",
        "  build: %s" % s["config"]["motor_mode"],
        "  radio: boot mode %s, active %s, %s" % (r["mode"], r["active"] or "none", net),
        "  motors: " + " ".join("%s=%d" % (m, s["motors"][m]) for m in s["config"]["motors"]),
        "  servo: %s" % ("released" if servo is None else servo),
        "  battery: " + _battery_line(s["battery"]) + (", LOW: motors refused" if s["low_battery"] else ""),
        "  st3215: ids %s, bus %s" % (_ids(st["ids"]), _bus_name(st["bus"])),
        "  last stop: %s" % (s["last_stop"] or "none"),
    ]


def _bus_name(impl):
    if impl == "c":
        return "C module"
    if impl == "python":
        return "Python"
    return "unavailable"


# --- settings --------------------------------------------------------------
def _shown(v):
    if v is True or v is False:
        return "1" if v else "0"
    if isinstance(v, dict) or v is None:
        import json

        return json.dumps(v)
    return str(v)


def _get(app, args):
    _n(args, 0, 1)
    pub = app.commands.get_settings(args[0] if args else None)
    lines = ["%s = %s" % (k, _shown(pub[k])) for k in sorted(pub)]
    return lines if args else ["settings:"] + ["  " + l for l in lines]


def _set(app, args):
    # No value sets the empty text (clears api_token, for example).
    _n(args, 1, 2)
    from .commands import AT_BOOT

    name = args[0]
    pub = app.commands.set_setting(name, args[1] if len(args) > 1 else "")
    note = " (takes effect after reboot)" if name in AT_BOOT else ""
    return "settings: %s = %s%s" % (name, _shown(pub[name]), note)


def _help(app, args):
    _n(args, 0, 1)
    if args:
        e = TABLE.get(args[0])
        if e is None:
            raise Usage("unknown command '%s'" % args[0])
        if args[0] == "st":
            return ["%-38s %s" % (u, h) for u, h in ST_HELP]
        return "%s  %s" % (e[1], e[2])
    lines = ["commands:"]
    for name in ORDER:
        e = TABLE[name]
        if name == "st":
            lines.extend("  %-38s %s" % (u, h) for u, h in ST_HELP)
        else:
            lines.append("  %-38s %s" % (e[1], e[2]))
    return lines


# --- ST3215 bus servos ---------------------------------------------------------
async def _st_list(app, args):
    _n(args, 0)
    return "st: ids " + _ids(await app.commands.st_list())


async def _st_scan(app, args):
    if len(args) == 1:
        raise Usage("give both <from> and <to>")
    _n(args, 0, 2)
    return "st: ids " + _ids(await app.commands.st_scan(*args))


async def _st_all(app, args):
    from .commands import st_id

    targets = {}
    i = 0
    while i < len(args) and "=" in args[i]:
        sid, pos = args[i].split("=", 1)
        sid = st_id(sid)
        if sid in targets:
            raise CommandError("ST3215 id %d given twice" % sid)
        targets[sid] = pos
        i += 1
    if not targets:
        raise Usage("give at least one <id>=<pos>")
    o = _options(args[i:], ("speed", "acc"))
    r = await app.commands.st_move_all(targets, o.get("speed"), o.get("acc"))
    moved = " ".join("%d=%d" % (sid, pos) for sid, pos in zip(r["moved"], r["positions"]))
    return "st: moving %s (%s)" % (moved, _sa(r))


async def _st_torque_all(app, args):
    _n(args, 1)
    r = await app.commands.st_torque(None, args[0])
    return "st: torque %s for ids %s" % ("on" if r["torque"] else "off", _ids(r["ids"]))


async def _st_pos(app, args):
    if len(args) < 2:
        raise Usage("missing argument")
    o = _options(args[2:], ("speed", "acc"))
    r = await app.commands.st_move(args[0], args[1], o.get("speed"), o.get("acc"))
    return "st %d: moving to %d (%s)" % (r["id"], r["position"], _sa(r))


async def _st_torque(app, args):
    _n(args, 2)
    r = await app.commands.st_torque(args[0], args[1])
    return "st %d: torque %s" % (r["id"], "on" if r["torque"] else "off")


async def _st_setid(app, args):
    from .commands import st_id

    _n(args, 2)
    ids = await app.commands.st_setid(args[0], args[1])
    return "st %d: id is now %d; ids %s" % (st_id(args[0]), st_id(args[1]), _ids(ids))


async def _st_ping(app, args):
    _n(args, 1)
    r = await app.commands.st_ping(args[0])
    err = " (status error 0x%02X)" % r["error"] if r.get("error") else ""
    return "st %d: ok%s" % (r["id"], err)


async def _st_state(app, args):
    _n(args, 1)
    d = await app.commands.st_state(args[0])
    return "st %d: position %d, speed %d, load %d, voltage %d.%d V, temperature %d C, moving %d, current %d, error 0x%02X" % (
        d["id"], d["position"], d["speed"], d["load"], d["voltage"] // 10, d["voltage"] % 10,
        d["temperature"], d["moving"], d["current"], d["error"])


# st <word> ...: name -> (handler, usage)
ST_WORDS = {
    "list": (_st_list, "st list"),
    "scan": (_st_scan, "st scan [<from> <to>]"),
    "all": (_st_all, "st all <id>=<pos> ... [speed <s>] [acc <a>]"),
    "torque": (_st_torque_all, "st torque <0|1>"),
}
# st <id> <verb> ...: verb -> (handler, usage)
ST_VERBS = {
    "pos": (_st_pos, "st <id> pos <v> [speed <s>] [acc <a>]"),
    "torque": (_st_torque, "st <id> torque <0|1>"),
    "setid": (_st_setid, "st <id> setid <new>"),
    "ping": (_st_ping, "st <id> ping"),
    "state": (_st_state, "st <id> state"),
}
ST_HELP = (
    ("st list", "rescan ids 1-20, print the ids"),
    ("st scan [<from> <to>]", "rescan an id range (default 1-20)"),
    ("st all <id>=<pos> ... [speed <s>] [acc <a>]", "move discovered servos together"),
    ("st torque <0|1>", "torque off/on for all discovered"),
    ("st <id> pos <v> [speed <s>] [acc <a>]", "move one servo (0-4095)"),
    ("st <id> torque <0|1>", "torque off/on for one servo"),
    ("st <id> setid <new>", "change a servo's id, then rescan"),
    ("st <id> ping", "ping one servo"),
    ("st <id> state", "position, load, voltage, temperature"),
)


def _st_resolve(words):
    # words after "st" -> (handler, usage, args)
    if words and words[0] in ST_WORDS:
        h, u = ST_WORDS[words[0]]
        return h, u, words[1:]
    if len(words) >= 2 and words[1] in ST_VERBS:
        h, u = ST_VERBS[words[1]]
        return h, u, [words[0]] + words[2:]
    if not words:
        raise Usage("missing st command")
    if len(words) == 1:
        raise Usage("unknown st command '%s'" % words[0])
    raise Usage("unknown st command '%s %s'" % (words[0], words[1]))


# name -> (handler, usage, help); ORDER is the order `help` lists them in.
TABLE = {
    "help": (_help, "help [<command>]", "list the commands"),
    "status": (_status, "status", "radio, IP, motors, servo, battery, ST"),
    "wifi": (_wifi, "wifi <ssid> [<password>]", "save WiFi; no password: open network"),
    "wi": (_radio("wifi"), "wi", "store WiFi boot mode and reboot"),
    "ble": (_radio("ble"), "ble", "store BLE boot mode and reboot"),
    "m": (_m, "m <power>", "set all motors (-100..100)"),
    "ma": (_motor("a"), "ma <power>", "set motor A"),
    "mb": (_motor("b"), "mb <power>", "set motor B"),
    "mc": (_motor("c"), "mc <power>", "set motor C (four_motor)"),
    "md": (_motor("d"), "md <power>", "set motor D (four_motor)"),
    "servo": (_servo, "servo <angle>", "set the PWM servo (0..180)"),
    "battery": (_battery, "battery", "battery voltage and percentage"),
    "config": (_config, "config", "motor configuration of this build"),
    "st": (None, _ST, "ST3215 bus servos"),
    "reboot": (_reboot, "reboot", "restart the firmware"),
    "get": (_get, "get [<name>]", "show the settings (secrets masked)"),
    "set": (_set, "set <name> [<value>]", "change a setting (no value: empty)"),
}
ORDER = ["help", "status", "wifi", "wi", "ble", "m", "ma", "mb", "mc", "md", "servo", "battery", "config",
         "st", "get", "set", "reboot"]

# Secret words live in console (the editor needs them before this module
# loads); the same dict and function, here for add() and old callers.
from .line_editor import SECRET, secret_from  # noqa: E402


def add(name, handler, usage, help_text, secret=None):
    TABLE[name] = (handler, usage, help_text)
    if name not in ORDER:
        ORDER.append(name)
    if secret is not None:
        SECRET[name] = secret


async def execute(app, line):
    # One line (bytes) -> list of answer lines.
    try:
        text = line.decode()
    except UnicodeError:
        return ["error: line is not valid UTF-8 text"]
    words = text.split()
    if not words:
        return []
    name = words[0]
    entry = TABLE.get(name)
    if entry is None:
        return ["error: unknown command '%s' (try help)" % name]
    handler, usage, _ = entry
    args = words[1:]
    try:
        if handler is None:  # st: the sub-command picks handler and usage
            usage = _ST
            handler, usage, args = _st_resolve(args)
        r = handler(app, args)
        if hasattr(r, "send"):
            r = await r
    except CommandError as e:
        return ["error: %s (usage: %s)" % (e.message, usage)]
    except Exception as e:  # a fault (flash, bus) must not end the console
        return ["error: command failed (%s) (usage: %s)" % (e, usage)]
    if isinstance(r, str):
        return [r]
    return list(r)
