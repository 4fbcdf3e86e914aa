# The REST API and the WebSocket /ws on microdot: URLs become command calls,
# results become the API reference's JSON. Validation is the command layer's;
# this package translates. The face holds the route table, the routes every
# front end uses and what the parts share (reply, arg, who). Parts, each
# loaded on first use:
#   server.py     the server: request-head checks, socket and time limits (at boot, by serve)
#   st.py         /st...: the ST3215 bus servo routes (the first /st request)
#   setup.py      /, /ui, /config, /settings, /radio/ble (the first of them); ui.html is its page
#   ota.py        /ota...: updates over WiFi (the first)
#   errors.py     refusals: their JSON answers, status texts, drain (the first refusal)
#   token.py      the API token check (the first request once a token is set)
#   ws.py         the WebSocket /ws, framed by ws_frames.py (the first client)
# The cold parts keep nothing between requests and are forgotten after each
# (esp32motor.release): setup.py, ota.py (and the update modules it loaded),
# errors.py; ws.py and ws_frames.py when the last WebSocket client has left.
# st.py (a servo client's every request) and token.py stay.
import json

from microdot import Response

from .. import release
from ..compat import in_order, obj, settle
from ..errors import CommandError

JSON = "application/json"
_BATTERY = ("voltage", "voltage_mv", "percentage")  # the API reference's order
_HEARTBEAT = ("ok", "timeout_ms")  # the README's order

# The routes: one text per number of path segments (a path can only fit the
# patterns with its own count, so a request splits just one text), each a
# list of "pattern handler" pairs in microdot's order (the first pattern that
# fits wins, so the literal /st routes come before /st/<sid>). A <name> is
# one non-empty segment, handed to the handler as the argument `name`. The
# handler is "part.function", that function of the part ("st.pos": pos in
# st.py), or one of the routes every front end uses, answered in run
# ("health"). A path no pattern fits: 404.
ROUTES = (
    "/ setup.index /ui setup.ui /health health /config setup.config /state state /battery battery"
    " /servo servo /motors motors /settings setup.settings /heartbeat heartbeat /st st.ids /ws ws.upgrade"
    " /ota ota.status",
    "/radio/ble setup.radio_ble /servo/<angle> servo /motor/<mid> motor /st/scan st.scan /st/all st.move_all"
    " /st/telemetry st.telemetry /ota/bundle ota.bundle /ota/firmware ota.firmware /ota/rollback ota.rollback"
    " /st/<sid> st.state",
    "/motor/<mid>/<power> motor /st/torque/<on> st.torque /st/<sid>/ping st.ping",
    "/st/<sid>/pos/<pos> st.pos /st/<sid>/torque/<on> st.torque /st/<sid>/setid/<new> st.setid",
)


def part(name):
    # The part a route's handler is in, loaded with its first request.
    if name == "st":
        from . import st as m
    elif name == "setup":
        from . import setup as m
    elif name == "ota":
        from . import ota as m  # the update receiver loads with the first upload
    elif name == "ws":
        from . import ws as m
    return m  # (tests/pure/test_http_routes.py checks that every name is one)


def route(path):
    # -> (handler, url_args) of the first pattern that fits path, as
    # microdot's regex for it would, or None.
    parts = path.split("/")
    n = len(parts) - 1
    table = (ROUTES[n - 1] if 0 < n <= len(ROUTES) else "").split()
    for i in range(0, len(table), 2):
        p = table[i]
        if "<" not in p:  # a literal pattern fits only its own path
            if p == path:
                return table[i + 1], {}
            continue
        args = {}
        for q, s in zip(p.split("/"), parts):
            if q[:1] == "<":
                if not s:
                    break
                args[q[1:-1]] = s
            elif q != s:
                break
        else:
            return table[i + 1], args
    return None


async def run(req, **kw):
    # Every route runs through here (the server's find_route hands it the
    # handler in req.g.handler): the routes every front end uses are answered
    # here, the others by their part's function (sync or async). A
    # CommandError becomes its status and JSON.
    h = req.g.handler
    c = req.app.cmd
    try:
        if h == "health":
            r = {"healthy": True}
        elif h == "state":
            r = c.snapshot()
        elif h == "battery":
            r = in_order(c.battery(), _BATTERY)
        elif h == "servo":
            r = {"angle": c.set_servo(kw.get("angle") or arg(req, "angle"))}
        elif h == "motors":  # only the given motors change, all at once; the others are null
            ids = req.app.ids
            values = {}
            for m in ids:
                if m in req.args:
                    values[m] = arg(req, m)
            r = in_order(c.set_named_motors(values, who(req)), ids)  # a, b, c, d as the API reference
        elif h == "motor":
            m = kw["mid"]
            r = obj("motor", m, "power", c.set_motor(m, kw.get("power") or arg(req, "power"), who(req)))
        elif h == "heartbeat":
            r = in_order(c.heartbeat(arg(req, "timeout_ms"), who(req)), _HEARTBEAT)
        else:
            i = h.find(".")
            p = h[:i]
            m = part(p)
            try:
                r = await settle(getattr(m, h[i + 1:])(req, **kw))
            finally:
                # cold: forgotten after the request (ota.py not while an
                # update is being received: it serves the upload)
                if p == "setup" or p == "ota" and req.app.app.ota_busy is None:
                    release(m.__name__)
    except CommandError as e:
        return reply({"error": e.message}, e.status)
    return reply(r) if isinstance(r, (dict, list)) else r


def reply(obj, status=200, headers=None):
    h = {"Content-Type": JSON}
    if headers:
        h.update(headers)
    why = None
    if status != 200:
        from . import errors  # the status line's text, for a refusal: forgotten after

        why = errors.reason(status)
        release(errors.__name__)
    return Response(json.dumps(obj), status, h, why)


def arg(req, name):
    # One query parameter as text, or None; a repeated one cannot become a
    # single command argument.
    if name not in req.args:
        return None
    values = req.args.getlist(name)
    if len(values) != 1:
        raise CommandError("Parameter '%s' given more than once" % name)
    return values[0]


def who(req):
    # Plain HTTP has no connection from one request to the next, so the
    # client that holds motor control is its address, plus an optional
    # ?client=<name> for several programs on one machine (README "Who holds control").
    a = req.client_addr
    name = arg(req, "client")
    if name is not None and not 0 < len(name) <= 32:
        raise CommandError("client must be 1 to 32 characters")
    # a (host, port) tuple; a sockaddr's bytes on the unix port (the address at 4..8)
    ip = a[0] if isinstance(a, tuple) else bytes(a[4:8]) if a else ""
    return "http %s %s" % (ip, name) if name else "http %s" % (ip,)


def create_app(app):
    # The REST API's server for app (app.py, the tests and the bench build it with this).
    from .server import Server

    return Server(app)


def serve(app):
    # The server, listening on the board's address until the app stops.
    from .server import serve

    return serve(app)
