# The REST API's update routes (http_api loads this on first use). The two
# POST routes are the only ones that take a body; http_api raises the body
# limit for them alone and streams the body here (ota.receive reads it in
# pieces); the status and rollback are ota/status.py's. Refusals are CommandErrors: JSON answers that changed nothing.
from .setup import _AfterSend
from .server import _JSON


def _answer(req, r):
    # The answer, then the reboot once it has gone out.
    import json

    from microdot import Response

    cmd = req.app.cmd
    body = json.dumps(r).encode()
    res = Response(_AfterSend(body, lambda: cmd.reboot("ota " + r.get("kind", "rollback"))), 200,
                   {"Content-Type": _JSON})
    res.headers["Content-Length"] = str(len(body))
    return res


async def _upload(req, kind):
    from ..ota.receive import receive

    r = await receive(req.app.app, req.stream, req.content_length, kind)
    return _answer(req, r)


def ota_bundle(req):
    return _upload(req, "bundle")


def ota_firmware(req):
    return _upload(req, "firmware")


def ota(req):
    from ..ota.status import status

    return status(req.app.app)


def ota_rollback(req):
    from ..ota.status import rollback

    return _answer(req, rollback(req.app.app))
