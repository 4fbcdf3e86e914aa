# The console's read-only verbs (status, battery, config, version), loaded
# for each such line and released after it; table.py has their
# entries (usage, how many words).


def status(app, args):
    # The same snapshot as GET /state.
    s = app.commands.snapshot()
    r = s["radio"]
    st = s["st"]
    v = s["servo"]["angle"]
    net = "wifi %s" % r["wifi"]
    if r["ip"]:
        net += ", IP " + r["ip"]
    m = "  motors:"
    for k in s["config"]["motors"]:
        m += " %s=%d" % (k, s["motors"][k])
    ids = " ".join(map(str, st["ids"])) if st["ids"] else "none"
    bus = {"c": "C module", "python": "Python"}.get(st["bus"], "unavailable")
    return [
        "status:",
        "  build: %s" % s["config"]["motor_mode"],
        "  radio: boot mode %s, active %s, %s" % (r["mode"], r["active"] or "none", net),
        m,
        "  servo: %s" % ("released" if v is None else v),
        "  battery: " + _battery(s["battery"]) + (", LOW: motors refused" if s["low_battery"] else ""),
        "  st3215: ids %s, bus %s" % (ids, bus),
        "  last stop: %s" % (s["last_stop"] or "none"),
        "  firmware: esp32motor %s%s" % (s["version"], " (on probation after an update)" if s["probation"] else ""),
    ]


def _battery(b):
    return "%s V (%d mV), %d%%" % (b["voltage"], b["voltage_mv"], b["percentage"])


def battery(app, args):
    return "battery: " + _battery(app.commands.battery())


def config(app, args):
    d = app.commands.config()
    return "config: %s, %d motors (%s)" % (d["motor_mode"], d["motor_count"], ", ".join(d["motors"]))


def version(app, args):
    return "version: " + app.commands.version()
