# The REST API's update routes (the face loads this with the first and
# forgets it after each). The two POST routes are the only ones that take a
# body; the server raises the body limit for them alone and the body is
# streamed here (ota/receive.py reads it in pieces); the status and rollback
# are ota/status.py's. Refusals are CommandErrors: JSON answers that changed
# nothing. Each request forgets the update modules it loaded (esp32motor.release:
# they keep nothing between calls); those loaded before stay (an upload in
# flight holds them, an update on probation holds ota/status.py).
import sys

from .. import release

_LOADS = ("esp32motor.ota.status", "esp32motor.ota.receive", "esp32motor.ota.format", "esp32motor.ota.firmware",
          "esp32motor.ota.appslot", "esp32motor.http.setup")  # (appslot: receive.py imports it)


def _unloaded():
    # -> those of _LOADS not loaded now: this request forgets them after.
    return [n for n in _LOADS if n not in sys.modules]


def _forget(names):
    for n in names:
        release(n)


def _answer(req, r):
    # The answer, then the reboot once it has gone out.
    from .setup import reply_then

    cmd = req.app.cmd
    return reply_then(r, lambda: cmd.reboot("ota " + r.get("kind", "rollback")))


async def _upload(req, kind):
    loads = _unloaded()
    try:
        from ..ota.receive import receive

        r = await receive(req.app.app, req.stream, req.content_length, kind)
        return _answer(req, r)
    finally:
        _forget(loads)


def bundle(req):
    return _upload(req, "bundle")


def firmware(req):
    return _upload(req, "firmware")


def status(req):
    loads = _unloaded()
    try:
        from ..ota.status import status

        return status(req.app.app)
    finally:
        _forget(loads)


def rollback(req):
    loads = _unloaded()
    try:
        from ..ota.status import rollback

        return _answer(req, rollback(req.app.app))
    finally:
        _forget(loads)
