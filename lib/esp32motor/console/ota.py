# The console's `ota` verbs (loaded for each `ota` line and released after
# it): the update status and a forced rollback, through the same calls as HTTP
# (ota/status.py, released after its call unless an update on probation holds it).
from .. import cold
from ..errors import CommandError

_STATUS = "esp32motor.ota.status"


def run(app, args):
    if len(args) != 1 or args[0] not in ("status", "rollback"):
        raise CommandError("say status or rollback")
    if args[0] == "rollback":
        r = cold(_STATUS, "rollback", app)
        app.commands.reboot("ota rollback")
        return "ota: rolled back (%s) to %s, rebooting" % (r["rollback"], r["to"])
    s = cold(_STATUS, "status", app)
    lines = [
        "ota:",
        "  version: %s%s" % (s["version"], " (on probation after an update)" if s["probation"] else ""),
        "  running: %s app%s" % (s["app"], "" if "partition" not in s else ", partition " + s["partition"]["running"]),
        "  updates: %s" % ("on (ota_key set)" if s["enabled"] else "off (set ota_key to allow them)"),
        "  last result: %s" % (s["last_result"] or "none"),
        "  rollback: %s" % (s["rollback"] or "nothing to roll back to"),
    ]
    p = s.get("progress")
    if p:
        lines.append("  receiving %s: %d of %d bytes" % (p["kind"], p["received"], p["total"]))
    return lines
