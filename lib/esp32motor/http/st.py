# The REST API's ST3215 bus servo routes, mirroring the console's `st` verbs
# (the face loads this with the first /st request; its ROUTES name each
# function). A handler may return the command's coroutine: the face's run
# awaits it.
from ..compat import in_order
from . import arg

# The answers in the README's order on both runtimes (MicroPython's dicts
# keep none): GET /st/<id> id first, error last; the others as its table
_STATE = ("id", "position", "speed", "load", "voltage", "temperature", "moving", "current", "error")
_MOVE = ("id", "position", "speed", "acc")
_MOVE_ALL = ("moved", "positions", "speed", "acc")
_POLL = ("ms", "ids", "hz", "max_hz")


def _ids(r):
    return r if isinstance(r, dict) else {"ids": list(r)}


def ids(req):
    # /st: the discovered ids.
    return _ids(req.app.cmd.st_ids())


async def state(req, sid):
    return in_order(await req.app.cmd.st_state(sid), _STATE)


async def scan(req):
    return _ids(await req.app.cmd.st_scan(arg(req, "from"), arg(req, "to")))


async def move_all(req):
    targets = {}
    for k in req.args:
        if k not in ("speed", "acc", "token"):
            targets[k] = arg(req, k)
    return in_order(await req.app.cmd.st_move_all(targets, speed=arg(req, "speed"), acc=arg(req, "acc")), _MOVE_ALL)


async def torque(req, on, sid=None):
    r = await req.app.cmd.st_torque(sid, on)  # no id: every discovered servo
    return in_order(r, ("ids" if sid is None else "id", "torque"))


async def pos(req, sid, pos):
    return in_order(await req.app.cmd.st_move(sid, pos, speed=arg(req, "speed"), acc=arg(req, "acc")), _MOVE)


async def setid(req, sid, new):
    return _ids(await req.app.cmd.st_setid(sid, new))


async def ping(req, sid):
    return in_order(await req.app.cmd.st_ping(sid), ("id", "ok", "error"))


def telemetry(req):
    # /st/telemetry?hz=&ms=&ids=: telemetry's rate and servos; none: as it runs.
    return in_order(req.app.cmd.st_telemetry(arg(req, "hz"), arg(req, "ids"), arg(req, "ms")), _POLL)
