# The console's `st` verbs (ST3215 bus servos), loaded with the first `st`
# line; table.py has their entries (usage, how many words). Each gets
# the words after its name, for `st <id> ...` the id first.
from ..commands import st_id
from ..errors import CommandError


def _ids(ids):
    return " ".join(map(str, ids)) if ids else "none"


def _options(args, i):
    # "speed 100 acc 50" from args[i]: text, the command layer parses it.
    o = {}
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
    return o.get("speed"), o.get("acc")


def _moving(s, r):
    return "%s (speed %d, acc %d)" % (s, r["speed"], r["acc"])


async def list_ids(app, args):
    return "st: ids " + _ids(await app.commands.st_list())


async def scan(app, args):
    if len(args) == 1:
        raise CommandError("give both <from> and <to>")
    return "st: ids " + _ids(await app.commands.st_scan(*args))


async def move_all(app, args):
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
    speed, acc = _options(args, i)
    r = await app.commands.st_move_all(targets, speed, acc)
    s = "st: moving"
    for sid, pos in zip(r["moved"], r["positions"]):
        s += " %d=%d" % (sid, pos)
    return _moving(s, r)


async def torque_all(app, args):
    r = await app.commands.st_torque(None, args[0])
    return "st: torque %s for ids %s" % ("on" if r["torque"] else "off", _ids(r["ids"]))


async def telemetry(app, args):
    hz = ids = None
    if args and args[0] != "ids":
        hz = "0" if args[0] == "off" else args[0]
        args = args[1:]
    if args:
        if args[0] != "ids" or len(args) != 2:
            from .table import entry, usage

            raise CommandError("usage: " + usage(entry("st telemetry")))
        ids = args[1]
    r = app.commands.st_telemetry(hz, ids)
    if not r["ms"]:
        return "st: telemetry off"
    return "st: telemetry every %d ms (%d Hz now, the wire allows %d) for ids %s" % (
        r["ms"], r["hz"], r["max_hz"], _ids(r["ids"]))


async def move(app, args):
    speed, acc = _options(args, 2)
    r = await app.commands.st_move(args[0], args[1], speed, acc)
    return _moving("st %d: moving to %d" % (r["id"], r["position"]), r)


async def torque(app, args):
    r = await app.commands.st_torque(args[0], args[1])
    return "st %d: torque %s" % (r["id"], "on" if r["torque"] else "off")


async def setid(app, args):
    ids = await app.commands.st_setid(args[0], args[1])
    return "st %d: id is now %d; ids %s" % (st_id(args[0]), st_id(args[1]), _ids(ids))


async def ping(app, args):
    r = await app.commands.st_ping(args[0])
    return "st %d: ok%s" % (r["id"], " (status error 0x%02X)" % r["error"] if r.get("error") else "")


async def state(app, args):
    d = await app.commands.st_state(args[0])
    return ("st %d: position %d, speed %d, load %d, voltage %d.%d V, temperature %d C, moving %d, current %d, "
            "error 0x%02X") % (
        d["id"], d["position"], d["speed"], d["load"], d["voltage"] // 10, d["voltage"] % 10,
        d["temperature"], d["moving"], d["current"], d["error"])


async def unknown(app, args):
    # An st line no other entry matches.
    if not args:
        raise CommandError("missing st command")
    if args[0].isdigit() and len(args) == 1:  # st 1: the id, and no verb yet
        raise CommandError("st %s needs what to do: pos <v>, torque <0|1>, setid <new>, ping or state" % args[0])
    raise CommandError("unknown st command '%s'" % " ".join(args[:2]))
