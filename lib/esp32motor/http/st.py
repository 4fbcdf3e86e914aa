# The REST API's ST3215 bus servo routes, mirroring the console's `st` verbs
# (the face loads this with the first /st request; its ROUTES name each
# function). A handler may return the command's coroutine: the face's run
# awaits it.
from ..compat import in_order
from . import arg

# GET /st/<id>, in the README's order on both runtimes: id first, error last
_STATE = ("id", "position", "speed", "load", "voltage", "temperature", "moving", "current", "error")


def _ids(r):
    return r if isinstance(r, dict) else {"ids": list(r)}


def ids(req):
    # /st: the discovered ids.
    return _ids(req.app.cmd.st_ids())


async def state(req, sid):
    return in_order(await req.app.cmd.st_state(sid), _STATE)


async def scan(req):
    return _ids(await req.app.cmd.st_scan(arg(req, "from"), arg(req, "to")))


def move_all(req):
    targets = {}
    for k in req.args:
        if k not in ("speed", "acc", "token"):
            targets[k] = arg(req, k)
    return req.app.cmd.st_move_all(targets, speed=arg(req, "speed"), acc=arg(req, "acc"))


def torque(req, on, sid=None):
    return req.app.cmd.st_torque(sid, on)  # no id: every discovered servo


def pos(req, sid, pos):
    return req.app.cmd.st_move(sid, pos, speed=arg(req, "speed"), acc=arg(req, "acc"))


async def setid(req, sid, new):
    return _ids(await req.app.cmd.st_setid(sid, new))


def ping(req, sid):
    return req.app.cmd.st_ping(sid)


def telemetry(req):
    # /st/telemetry?hz=&ms=&ids=: telemetry's rate and servos; none: as it runs.
    return req.app.cmd.st_telemetry(arg(req, "hz"), arg(req, "ids"), arg(req, "ms"))
