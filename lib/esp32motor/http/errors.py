# The REST API's answers to refused requests, as JSON (the server loads this
# with the first one): microdot's 400, 404, 405, 413 and 500, and the 401 of
# the API token. A command's own errors are answered by the face's run;
# the face's reply takes every status line's text from here.
import asyncio

from microdot import Microdot, Request

from . import reply

# The status lines' texts, and the refusals' answers: "|code text|" tables,
# one string costs far less heap than a dict of strings.
REASONS = ("|400 Bad Request|401 Unauthorized|403 Forbidden|404 Not Found|405 Method Not Allowed"
           "|408 Request Timeout|409 Conflict|411 Length Required|413 Payload Too Large"
           "|500 Internal Server Error|502 Bad Gateway|503 Service Unavailable|504 Gateway Timeout|")
# Why the server refused a head (its _refuse keys); a %d is the head limit it
# set for microdot.
_REFUSED = ("|1 Malformed request|2 Request head too large (max %d bytes)|3 Incomplete request"
            "|4 HTTP version must be HTTP/1.0 or HTTP/1.1|5 Transfer-Encoding is not supported (the API takes no body)|")
_ERRORS = ("|400 Bad request|401 Missing or wrong API token (send Authorization: Bearer <token> or ?token=<token>)"
           "|404 Not found (GET / lists the endpoints)|405 Method not allowed (the API takes GET only)"
           "|413 Request too large (the API takes no body)|500 Internal error|")


def _refused(api):
    # The reason kept by the connection this task reads (the server runs a
    # task per connection).
    task = asyncio.current_task()
    for head in api.conns:
        if head.task is task:
            return head.refused
    return None


def reason(code, table=REASONS):
    # The text for code in a "|code text|" table, or None.
    k = "|%d " % code
    i = table.find(k)
    return None if i < 0 else table[i + len(k):table.find("|", i + 1)]


async def error_response(api, req, status, why_microdot=None):
    why = reason(status, _ERRORS)
    if why is None:
        return await Microdot.error_response(api, req, status, why_microdot)
    h = None
    if status == 400 and req is None:  # a head microdot could not read: why the server refused it
        key = _refused(api)
        if key:
            why = reason(key, _REFUSED)
            if "%d" in why:
                why %= Request.max_readline
    elif status == 401:
        h = {"WWW-Authenticate": "Bearer"}
    elif status == 405:
        from .server import UPLOADS  # loaded at boot

        h = {"Allow": "GET"}
        if req is not None and req.path in UPLOADS:  # an update upload takes POST alone
            h["Allow"] = "POST"
            why = "Method not allowed (this path takes POST only: an update upload)"
    elif status == 413:
        from ..clients import drain  # only here: a 404 or a bad value does not load it

        await drain(req.sock[0])  # the body it will not read
    return reply({"error": why}, status, h)
