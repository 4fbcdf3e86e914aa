# The console's command table: each name's usage and who runs it. The
# common verbs run here; `st`, the setup verbs, `ota` and `help` live in
# st.py, setup.py, ota.py and help.py, loaded on first
# use. A handler turns words into command-layer calls and the result into one line (or a short block);
# values are validated only by the command layer. Extend with add().
from ..compat import const
from ..errors import CommandError

# Secret words live in session.py (the editor needs them before this module
# loads); the same dict and function, here for add() and old callers.
from .session import SECRET, secret_from  # noqa: F401

_CORE = const(0)   # _run below
_ST = const(1)     # st.py
_SETUP = const(2)  # setup.py
_HELP = const(3)   # help.py
_OTA = const(4)    # ota.py

# The built-in commands, one a line: name, who runs it (the digit of _CORE..
# _HELP above), the usage's words after the name. One text, not a dict of
# tuples: every object costs heap.
_BUILTIN = """
help 3 [<command>]
status 0
wifi 2 <ssid> [<password>]
wifi-forget 2
wi 2
ble 2
m 0 <power>
ma 0 <power>
mb 0 <power>
mc 0 <power>
md 0 <power>
servo 0 <angle>
battery 0
config 0
st 1 list | st scan [<from> <to>] | st all <id>=<pos> ... | st torque <0|1> | st <id> pos|torque|setid|ping|state ...
bridge 2 usb [<baud>]
get 2 [<name>]
set 2 <name> [<value>]
reboot 2
factory-reset 2 [yes]
version 0
ota 4 status|rollback
"""
TABLE = {}  # add()ed: name -> (handler, usage, help); these win over the built-ins
ORDER = []  # the add()ed names, listed by help after the built-ins


def add(name, handler, usage, help_text, secret=None):
    # handler(app, args) -> a line, lines, or a coroutine giving them.
    if name not in TABLE:
        ORDER.append(name)
    TABLE[name] = (handler, usage, help_text)
    if secret is not None:
        SECRET[name] = secret


def entry(name):
    # -> (who runs it, usage), or None for an unknown command.
    e = TABLE.get(name)
    if e:
        return e
    i = _BUILTIN.find("\n%s " % name)
    if i < 0:
        return None
    i += len(name) + 2
    return int(_BUILTIN[i]), name + _BUILTIN[i + 1:_BUILTIN.find("\n", i)]


def _n(args, lo, hi=None):
    # Exactly lo..hi words after the command.
    if len(args) < lo:
        raise CommandError("missing argument")
    if len(args) > (lo if hi is None else hi):
        raise CommandError("too many arguments")


def _run(app, name, args):
    # The common verbs, one function (each def costs heap).
    c = app.commands
    if name == "servo":
        _n(args, 1)
        return "servo: %d" % c.set_servo(args[0])
    if name[0] == "m":
        mid = name[1:]
        if mid:
            c.motor_index(mid)  # in two_motor, mc/md say why first
        _n(args, 1)
        if mid:
            return "motor %s: %d" % (mid, c.set_motor(mid, args[0], "console"))
        c.set_all_motors(args[0], "console")
        st = app.state
        s = "motors:"
        for i, m in enumerate(st.motor_ids):
            s += " %s=%d" % (m, st.motors[i])
        return s
    _n(args, 0)
    if name == "version":
        return "version: " + c.version()
    if name == "config":
        d = c.config()
        return "config: %s, %d motors (%s)" % (d["motor_mode"], d["motor_count"], ", ".join(d["motors"]))
    s = None if name == "battery" else c.snapshot()  # status: the same snapshot as GET /state
    b = c.battery() if s is None else s["battery"]
    b = "%s V (%d mV), %d%%" % (b["voltage"], b["voltage_mv"], b["percentage"])
    if s is None:
        return "battery: " + b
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
        "  battery: " + b + (", LOW: motors refused" if s["low_battery"] else ""),
        "  st3215: ids %s, bus %s" % (ids, bus),
        "  last stop: %s" % (s["last_stop"] or "none"),
        "  firmware: esp32motor %s%s" % (s["version"], " (on probation after an update)" if s["probation"] else ""),
    ]


async def execute(app, line):
    # One line (bytes) -> list of answer lines.
    try:
        words = line.decode().split()
    except UnicodeError:
        return ["error: line is not valid UTF-8 text"]
    if not words:
        return []
    name = words[0]
    e = entry(name)
    if e is None:
        return ["error: unknown command '%s' (try help)" % name]
    h, usage = e[0], e[1]
    args = words[1:]
    c = app.commands
    try:
        c.console_busy = True
        if h == _CORE:
            r = _run(app, name, args)
        elif callable(h):
            r = h(app, args)
        else:
            if h == _ST:
                from . import st as m  # loaded on first use: the st verbs, ~3 KiB of heap

                name, usage, args = m.resolve(args)  # the sub-command picks the usage
            elif h == _SETUP:
                from . import setup as m  # loaded on first use: settings, WiFi, radio, ~2 KiB
            elif h == _OTA:
                from . import ota as m  # loaded on first use: over-the-air updates
            else:
                from . import help as m  # loaded on first use: the help texts, ~2 KiB
            r = m.run(app, name, args)
        c.console_busy = False  # what the coroutine does meanwhile, other fronts do too
        if hasattr(r, "send"):
            r = await r
    except CommandError as e:
        c.console_busy = False
        # The usage helps only with what was typed (400), not with a state
        # that refuses (409) or a servo that does not answer (502/504).
        if e.status != 400:
            return ["error: " + e.message]
        return ["error: %s (usage: %s)" % (e.message, usage)]
    except Exception as e:  # a fault (flash, bus) must not end the console
        c.console_busy = False
        return ["error: command failed (%s)" % e]
    return [r] if isinstance(r, str) else list(r)
