# The console's verbs: one entry each in VERBS, which execute() looks up for
# every line, and the functions of the verbs that drive (motors, servo). An
# entry is one line of VERBS, its fields separated by ';' (the last two may
# be left off), in the order `help` lists them:
#   name      the verb; in "st <id> pos" a word in <> stands for any word,
#             which the function gets first in its args
#   function  "part.function": the function in that part, console/st.py,
#             setup.py, info.py, help.py or ota.py (loaded on first use); a
#             bare name: a function of this module. function(app, args) -> a
#             line, lines, or a coroutine giving them
#   words     how many words may follow the name: "fewest most", most "*"
#             for any; "-": the function checks them, saying something more
#             useful
#   usage     the words after the name, as errors and help print them
#   secret    the first word shown as '*' while typed and kept out of the
#             history (the verb is word 0)
# help.py has each verb's help text (only help reads them). A function turns
# words into command-layer calls and the result into text; values are
# validated only by the command layer. Parts other than st (servo verbs come
# line after line) are released after their call: they keep nothing between
# lines, and the next use loads them again. This module and st go when the
# console is idle (the face): they keep nothing between lines either (verbs
# from outside are the face's OUTSIDE).
from .. import release
from ..compat import const, settle
from ..errors import CommandError
from . import OUTSIDE

# a parsed entry (entries(), find())
NAME = const(0)
FUNCTION = const(1)   # "part.function", a bare name, or an OUTSIDE verb's function
FEWEST = const(2)     # None: the function counts the words
MOST = const(3)       # None: any
USAGE = const(4)
SECRET = const(5)     # 0: no secret word
HELP = const(6)       # an OUTSIDE verb's help text; None for VERBS (help.py has theirs)

VERBS = (
    "help; help.run; 0 1; [<command>]\n"
    "status; info.status; 0 0\n"
    "wifi; setup.wifi; 1 *; <ssid> [<password>]; 2\n"
    "wifi-forget; setup.wifi_forget; 0 0\n"
    "wi; setup.wi; 0 0\n"
    "ble; setup.ble; 0 0\n"
    "m; m; 1 1; <power>\n"
    # ma..md check their words: a motor the build lacks says so first
    "ma; ma; -; <power>\n"
    "mb; mb; -; <power>\n"
    "mc; mc; -; <power>\n"
    "md; md; -; <power>\n"
    "servo; servo; 1 1; <angle>\n"
    "battery; info.battery; 0 0\n"
    "config; info.config; 0 0\n"
    "st list; st.list_ids; 0 0\n"
    "st scan; st.scan; 0 2; [<from> <to>]\n"
    "st all; st.move_all; 0 *; <id>=<pos> ... [speed <s>] [acc <a>]\n"
    "st torque; st.torque_all; 1 1; <0|1>\n"
    "st telemetry; st.telemetry; 0 *; [<hz>|off] [ids <id>,...|all]\n"
    "st <id> pos; st.move; 1 *; <v> [speed <s>] [acc <a>]\n"
    "st <id> torque; st.torque; 1 1; <0|1>\n"
    "st <id> setid; st.setid; 1 1; <new>\n"
    "st <id> ping; st.ping; 0 0\n"
    "st <id> state; st.state; 0 0\n"
    # any other st line: says what is wrong (help does not list it)
    "st; st.unknown; 0 *; list | st scan [<from> <to>] | st all <id>=<pos> ... | st torque <0|1> "
    "| st <id> pos|torque|setid|ping|state ...\n"
    "bridge; setup.bridge; 1 2; usb [<baud>]\n"
    "get; setup.get_setting; 0 1; [<name>]\n"
    "set; setup.set_setting; 1 2; <name> [<value>]; 2\n"
    "reboot; setup.reboot; 0 0\n"
    "factory-reset; setup.factory_reset; 0 1; [yes]\n"
    "version; info.version; 0 0\n"
    "ota; ota.run; -; status|rollback\n"
)


def parse(text, function=None, help=None):
    # An entry's text -> [name, function, fewest, most, usage, secret, help].
    f = text.split(";")
    n = f[2].split()
    e = [f[0].strip(), function or f[1].strip(), None, None, "", 0, help]
    if n[0] != "-":
        e[FEWEST] = int(n[0])
        e[MOST] = None if n[1] == "*" else int(n[1])
    if len(f) > 3:
        e[USAGE] = f[3].strip()
    if len(f) > 4:
        e[SECRET] = int(f[4])
    return e


def entries(start=""):
    # Every entry whose text starts with `start`, parsed, in the order help
    # lists them (only those are parsed: a line typed parses a few).
    i = 0
    while i < len(VERBS):
        j = VERBS.find("\n", i)
        if VERBS.startswith(start, i):
            yield parse(VERBS[i:j])
        i = j + 1
    for t, function, text in OUTSIDE:
        if t.startswith(start):
            yield parse(t, function, text)


def entry(name):
    # The entry of that name, or None.
    for e in entries(name):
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
    for e in entries(w0):
        pattern = e[NAME].split()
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
    # -> (the function an entry names, the name of its part if that is
    # released after the call, else None); a part loads with its first verb.
    f = e[FUNCTION]
    if not isinstance(f, str):
        return f, None  # an OUTSIDE verb
    i = f.find(".")
    if i < 0:
        return globals()[f], None
    part = f[:i]
    if part == "st":
        from . import st as m

        return getattr(m, f[i + 1:]), None  # kept until idle: servo verbs come line after line
    if part == "setup":
        from . import setup as m
    elif part == "help":
        from . import help as m
    elif part == "ota":
        from . import ota as m
    elif part == "info":
        from . import info as m
    else:
        raise ValueError(part)
    return getattr(m, f[i + 1:]), m.__name__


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
    part = None
    try:
        c.console_busy = True
        if e[FEWEST] is not None:
            _count(args, e[FEWEST], e[MOST])
        f, part = function(e)
        r = f(app, held + args if held else args)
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
    finally:
        if part is not None:
            release(part)
    return [r] if isinstance(r, str) else list(r)


# --- the verbs that drive: motors and servo -----------------------------------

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
