# The REST API's answers to refused requests, as JSON (http_api loads this
# with the first one): microdot's 400, 404, 405, 413 and 500, and the 401 of
# the API token. A command's own errors are answered by http_api.
from microdot import Microdot

from .server import Server, _text, drain, reply

_ERRORS = ("|400 Bad request|401 Missing or wrong API token (send Authorization: Bearer <token> or ?token=<token>)"
           "|404 Not found (GET / lists the endpoints)|405 Method not allowed (the API takes GET only)"
           "|413 Request too large (the API takes no body)|500 Internal error|")


async def error_response(api, req, status, reason=None):
    why = _text(_ERRORS, status)
    if why is None:
        return await Microdot.error_response(api, req, status, reason)
    h = None
    if status == 400:
        why = (Server.bad_request if req is None else None) or why
        Server.bad_request = None
    elif status == 401:
        h = {"WWW-Authenticate": "Bearer"}
    elif status == 405:
        h = {"Allow": "GET"}
    elif status == 413:
        await drain(req.sock[0])  # the body it will not read
    return reply({"error": why}, status, h)
