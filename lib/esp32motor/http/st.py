# The REST API's ST3215 bus servo routes, mirroring the console's `st` verbs
# (http_api loads this on the first /st request). A handler may return the
# command's coroutine: http_api's _run awaits it.
from ..compat import in_order
from .server import arg

# GET /st/<id>, in the README's order on both runtimes: id first, error last
_STATE = ("id", "position", "speed", "load", "voltage", "temperature", "moving", "current", "error")


def _ids(r):
    return r if isinstance(r, dict) else {"ids": list(r)}


async def st(req, sid=None):
    # /st: the discovered ids; /st/<sid>: that servo's state.
    c = req.app.cmd
    return _ids(c.st_ids()) if sid is None else in_order(await c.st_state(sid), _STATE)


async def st_scan(req):
    return _ids(await req.app.cmd.st_scan(arg(req, "from"), arg(req, "to")))


def st_all(req):
    targets = {}
    for k in req.args:
        if k not in ("speed", "acc", "token"):
            targets[k] = arg(req, k)
    return req.app.cmd.st_move_all(targets, speed=arg(req, "speed"), acc=arg(req, "acc"))


def st_torque(req, on, sid=None):
    return req.app.cmd.st_torque(sid, on)  # no id: every discovered servo


def st_pos(req, sid, pos):
    return req.app.cmd.st_move(sid, pos, speed=arg(req, "speed"), acc=arg(req, "acc"))


async def st_setid(req, sid, new):
    return _ids(await req.app.cmd.st_setid(sid, new))


def st_ping(req, sid):
    return req.app.cmd.st_ping(sid)


def st_telemetry(req):
    # /st/telemetry?hz=&ms=&ids=: telemetry's rate and servos; none: as it runs.
    return req.app.cmd.st_telemetry(arg(req, "hz"), arg(req, "ids"), arg(req, "ms"))
