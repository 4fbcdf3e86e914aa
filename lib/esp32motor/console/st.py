# The console's `st` verbs (ST3215 bus servos), loaded with the first `st`
# line: resolve() picks the verb and its usage, run() does it.
from ..commands import st_id
from ..compat import const
from ..errors import CommandError
from .table import _n

_LIST = const(0)
_SCAN = const(1)
_ALL = const(2)
_TORQUE_ALL = const(3)
_TELEMETRY = const(4)
_POS = const(5)
_TORQUE = const(6)
_SETID = const(7)
_PING = const(8)
_STATE = const(9)

# st <word> ... (_LIST.._TELEMETRY), then st <id> <verb> ... (_POS.._STATE),
# one line each; help.py lists the same usages.
USAGE = """st list
st scan [<from> <to>]
st all <id>=<pos> ... [speed <s>] [acc <a>]
st torque <0|1>
st telemetry [<hz>|off] [ids <id>,...|all]
st <id> pos <v> [speed <s>] [acc <a>]
st <id> torque <0|1>
st <id> setid <new>
st <id> ping
st <id> state"""


def _ids(ids):
    return " ".join(map(str, ids)) if ids else "none"


def resolve(words):
    # words after "st" -> (verb, usage, args); st <id> <verb> keeps the id first.
    for v, u in enumerate(USAGE.split("\n")):
        w = u.split()
        if v < _POS:
            if words and words[0] == w[1]:
                return v, u, words[1:]
        elif len(words) >= 2 and words[1] == w[2]:
            return v, u, [words[0]] + words[2:]
    if not words:
        raise CommandError("missing st command")
    if words[0].isdigit() and len(words) == 1:  # st 1: the id, and no verb yet
        raise CommandError("st %s needs what to do: pos <v>, torque <0|1>, setid <new>, ping or state" % words[0])
    raise CommandError("unknown st command '%s'" % " ".join(words[:2]))


async def run(app, v, args):
    c = app.commands
    if v == _ALL or v == _POS:
        if v == _ALL:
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
                raise CommandError("give at least one <id>=<pos>")
        elif len(args) < 2:
            raise CommandError("missing argument")
        else:
            i = 2
        o = {}  # "speed 100 acc 50": text, the command layer parses it
        while i < len(args):
            w = args[i]
            if w != "speed" and w != "acc":
                raise CommandError("unexpected '%s'" % w)
            if w in o:
                raise CommandError("%s given twice" % w)
            if i + 1 >= len(args):
                raise CommandError("missing value after %s" % w)
            o[w] = args[i + 1]
            i += 2
        if v == _ALL:
            r = await c.st_move_all(targets, o.get("speed"), o.get("acc"))
            s = "st: moving"
            for sid, pos in zip(r["moved"], r["positions"]):
                s += " %d=%d" % (sid, pos)
        else:
            r = await c.st_move(args[0], args[1], o.get("speed"), o.get("acc"))
            s = "st %d: moving to %d" % (r["id"], r["position"])
        return "%s (speed %d, acc %d)" % (s, r["speed"], r["acc"])
    if v == _SCAN:
        if len(args) == 1:
            raise CommandError("give both <from> and <to>")
        _n(args, 0, 2)
        return "st: ids " + _ids(await c.st_scan(*args))
    if v == _LIST:
        _n(args, 0)
        return "st: ids " + _ids(await c.st_list())
    if v == _TELEMETRY:
        hz = ids = None
        if args and args[0] != "ids":
            hz = "0" if args[0] == "off" else args[0]
            args = args[1:]
        if args:
            if args[0] != "ids" or len(args) != 2:
                raise CommandError("usage: " + USAGE.split("\n")[_TELEMETRY])
            ids = args[1]
        r = c.st_telemetry(hz, ids)
        if not r["ms"]:
            return "st: telemetry off"
        return "st: telemetry every %d ms (%d Hz now, the wire allows %d) for ids %s" % (
            r["ms"], r["hz"], r["max_hz"], _ids(r["ids"]))
    if v == _TORQUE_ALL:
        _n(args, 1)
        r = await c.st_torque(None, args[0])
        return "st: torque %s for ids %s" % ("on" if r["torque"] else "off", _ids(r["ids"]))
    _n(args, 2 if v <= _SETID else 1)
    if v == _TORQUE:
        r = await c.st_torque(args[0], args[1])
        return "st %d: torque %s" % (r["id"], "on" if r["torque"] else "off")
    if v == _SETID:
        ids = await c.st_setid(args[0], args[1])
        return "st %d: id is now %d; ids %s" % (st_id(args[0]), st_id(args[1]), _ids(ids))
    if v == _PING:
        r = await c.st_ping(args[0])
        return "st %d: ok%s" % (r["id"], " (status error 0x%02X)" % r["error"] if r.get("error") else "")
    d = await c.st_state(args[0])
    return ("st %d: position %d, speed %d, load %d, voltage %d.%d V, temperature %d C, moving %d, current %d, "
            "error 0x%02X") % (
        d["id"], d["position"], d["speed"], d["load"], d["voltage"] // 10, d["voltage"] % 10,
        d["temperature"], d["moving"], d["current"], d["error"])
