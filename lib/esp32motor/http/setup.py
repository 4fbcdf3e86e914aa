# The REST API's setup routes (the face loads this with the first of them):
# the endpoint list, the controller page (ui.html), configuration, settings
# and the switch to BLE.
import json

from microdot import Response

from ..compat import in_order, obj
from ..errors import CommandError
from . import JSON, arg, reply

# The reference's endpoints its own list leaves out, then every other GET
# route (tests/pure/test_http_routes.py holds it to the route table).
_ADDED = ("/motors?<id>=<power>&... /health /config /battery /radio/ble /state /ws /ui /settings"
          " /settings?<name>=<value> /heartbeat?timeout_ms=<0-600000> /st /st/scan?from=<1-253>&to=<1-253> /st/<id>"
          " /st/<id>/pos/<0-4095>?speed=<0-4095>&acc=<0-254> /st/all?<id>=<pos>&...&speed=<0-4095>&acc=<0-254>"
          " /st/<id>/torque/<0|1> /st/torque/<0|1> /st/<id>/setid/<new> /st/<id>/ping"
          " /st/telemetry?hz=<0-1000>&ms=<0-60000>&ids=<id>,...|all /ota /ota/rollback")  # one text: less heap
_HTML = "text/html; charset=UTF-8"
PAGE = __file__.rsplit("/", 1)[0] + "/ui.html"


def endpoints(ids):
    # The reference's list for the motors this build has, then the additions.
    e = ["/servo/<angle>", "/servo?angle=<0-180>"]
    for m in ids:
        e.append("/motor/%s/<power>" % m)
    e.append("/motor/<%s>?power=<-100 to 100>" % "|".join(ids))
    e.extend(_ADDED.split())
    return e


def index(req):
    if "text/html" in req.headers.get("Accept", ""):
        return page()
    return obj("status", "ok", "message", "ESP32 Motor & Servo Controller", "endpoints", endpoints(req.app.ids))


def ui(req):
    return page()


def config(req):
    return in_order(req.app.cmd.config(), ("motor_mode", "motor_count", "motors"))  # the API reference's order


def settings(req):
    # No query: every setting (secrets masked); otherwise set them all
    # or none. `token` is the API token, never a setting.
    texts = {}
    for k in req.args:
        if k == "ota_key":  # whoever sets it may sign updates: the cable or the deploy tool only
            raise CommandError("ota_key is set over the serial console or with tools/deploy.py --ota-key", 403)
        if k != "token":
            texts[k] = arg(req, k)
    cmd = req.app.cmd
    return cmd.set_settings(texts) if texts else cmd.get_settings()


def radio_ble(req):
    cmd = req.app.cmd
    mode = cmd.set_radio_mode("ble", reboot=False)
    return reply_then(obj("ok", True, "mode", mode, "rebooting", True), lambda: cmd.reboot("radio mode ble"))


def reply_then(r, then):
    # r as JSON, then `then` once the answer has gone out (the reboot after
    # /radio/ble or an update never cuts the answer off).
    body = json.dumps(r).encode()
    res = Response(_AfterSend(body, then), 200, {"Content-Type": JSON})
    res.headers["Content-Length"] = str(len(body))
    return res


class _AfterSend:
    # A response body that runs `then` once the body has been written.
    def __init__(self, body, then):
        self.body = body
        self.then = then

    def __aiter__(self):
        return self

    async def __anext__(self):
        if self.body is None:
            then, self.then = self.then, None
            if then:
                then()
            raise StopAsyncIteration
        b, self.body = self.body, None
        return b


def page():
    # A frozen image holds the page as a bytes constant in flash (module
    # esp32motor_ui, generated at build time); a filesystem install streams
    # ui.html next to this module in small chunks. Neither costs much heap.
    try:
        from esp32motor_ui import PAGE as body

        return Response(body, 200, {"Content-Type": _HTML})
    except ImportError:
        pass
    import os

    try:
        os.stat(PAGE)
    except OSError:
        return reply({"error": "Controller page not installed (ui.html missing)"}, 404)
    return Response.send_file(PAGE, content_type=_HTML)
