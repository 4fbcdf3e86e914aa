# The REST API's update routes (the face loads this with the first). The two
# POST routes are the only ones that take a body; the server raises the body
# limit for them alone and the body is streamed here (ota/receive.py reads it in
# pieces); the status and rollback are ota/status.py's. Refusals are
# CommandErrors: JSON answers that changed nothing.


def _answer(req, r):
    # The answer, then the reboot once it has gone out.
    from .setup import reply_then

    cmd = req.app.cmd
    return reply_then(r, lambda: cmd.reboot("ota " + r.get("kind", "rollback")))


async def _upload(req, kind):
    from ..ota.receive import receive

    r = await receive(req.app.app, req.stream, req.content_length, kind)
    return _answer(req, r)


def bundle(req):
    return _upload(req, "bundle")


def firmware(req):
    return _upload(req, "firmware")


def status(req):
    from ..ota.status import status

    return status(req.app.app)


def rollback(req):
    from ..ota.status import rollback

    return _answer(req, rollback(req.app.app))
