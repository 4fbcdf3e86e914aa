# Over-the-air updates, the parts every boot of an update and GET /ota
# need (loaded on first use, without the receiver in receive.py): the status,
# the probation timer, confirming an update, a rollback, and the boot
# record's update keys. See receive.py for the flow.
import sys

from .. import VERSION
from ..compat import const
from ..errors import CommandError

PROBATION_MS = const(60000)  # an update must reach "serving" this soon
_MPY = getattr(sys.implementation, "_mpy", None)
MPY = None if _MPY is None else _MPY & 0xFF  # .mpy major version, None: CPython


def note(app, what, text):
    app.ota_last = what + ": " + text
    app.log("ota: " + text)


def switch(a, **kw):
    # The boot record's update keys, in one atomic replace (appslot.save).
    boot = a.boot
    if boot is None:  # an app started without run(): the record all the same
        from ..safety import Boot

        boot = a.boot = Boot(a.board.storage, a.log)
    boot.update(result=None, fw_rollback=None, **kw)


def partitions(app):
    # -> (running, next update) partition labels; CommandError on a board
    # without the OTA partition layout (stock images have one app partition).
    p = app.board.app_partitions()
    if p is None:
        raise CommandError("This board has no OTA partitions (flash an OTA image by cable once)", 409)
    if p[2] is None:
        raise CommandError("This firmware has no second app partition (flash an OTA image by cable once)", 409)
    return p[0], p[2]


def status(app):
    rec = app.boot.rec if app.boot else {}
    t = rec.get("trial")
    r = {"version": VERSION, "probation": bool(t), "last_result": getattr(app, "ota_last", None) or rec.get("result"),
         "app": rec.get("app") or "deployed", "rollback": _rollback_target(app, rec), "mpy": MPY,
         "motor_mode": app.cfg.motor_mode, "enabled": bool(app.settings.get("ota_key"))}
    if t:
        r["probation_from"] = t.get("from")
    if app.ota_busy is not None:
        r["progress"] = dict(app.ota_busy)
    p = app.board.app_partitions()
    if p is not None:
        r["partition"] = {"running": p[0], "boot": p[1]}
    return r


def _rollback_target(app, rec):
    if rec.get("updated") == "firmware":
        return "firmware"
    if "prev" in rec:
        return "bundle"
    return None


def rollback(app):
    # GET /ota/rollback, console `ota rollback`: back to what ran before the
    # last update, then reboot. -> the answer's dict.
    if app.boot:
        rec = app.boot.rec
    else:  # an app started without run() (tests, tools): the record all the same
        from .appslot import load

        rec = load(app.board.storage)
    what = _rollback_target(app, rec)
    if what is None:
        raise CommandError("Nothing to roll back to: no update was installed over the air", 409)
    if app.ota_busy is not None:
        raise CommandError("An update is being received", 409)
    if what == "firmware":
        cur, to = partitions(app)
        try:
            app.board.set_boot(to)
        except OSError as e:
            raise CommandError("Partition %s holds no bootable firmware (%s)" % (to, e), 409)
        # set_boot makes it a new image again: it boots on probation
        switch(app, updated=None, trial={
            "kind": "firmware", "version": "rollback", "from": VERSION, "booted": False,
            "part": to, "was": cur})
    else:
        prev = rec["prev"]
        switch(app, app=prev or None, prev=None, trial=None, updated=None)
        to = prev or "deployed"
    note(app, "ok", "rolled back to %s, rebooting" % to)
    return {"ok": True, "rollback": what, "to": to, "rebooting": True}


def confirm(app):
    # The app serves: the running firmware is marked valid (harmless on
    # every boot, ESP-IDF says; needed after a rollback too) and an update
    # on probation is kept.
    try:
        app.board.confirm_firmware()
    except OSError as e:  # -261: a bootloader built without rollback
        app.log("ota: mark_app_valid_cancel_rollback: %s" % e)
    boot = app.boot
    t = boot.rec.get("trial") if boot else None
    if not t or not t.get("booted"):
        return
    boot.update(trial=None, result="ok: %s %s is healthy (was %s)" % (t.get("kind"), t.get("version"), t.get("from")))
    app.ota_last = None
    app.state.probation = False
    app.state.notify("ota")
    app.log("ota: version %s passed probation" % VERSION)


async def probation(app):
    # An update on probation that does not serve within PROBATION_MS resets
    # the board (the boot then rolls back).
    board = app.board
    waited = 0
    while waited < PROBATION_MS:
        await board.sleep_ms(500)
        waited += 500
        t = app.boot.rec.get("trial")
        if not t:
            return
    app.log("ota: version %s did not reach serving within %d s, rolling back" % (VERSION, PROBATION_MS // 1000))
    app.stop("reboot")


def firmware_rollback(app):
    # At boot after a failed firmware trial (appslot.decide): a bootloader
    # without rollback runs the failed image again, so go back to the old
    # partition here. -> True when the board must reset into it.
    fr = app.boot.rec.get("fw_rollback")
    app.boot.update(fw_rollback=None)
    board = app.board
    p = board.app_partitions() if fr else None
    if p is None:
        return False
    try:
        if p[0] != fr[0]:
            return False  # the bootloader went back by itself
        board.set_boot(fr[1])
    except OSError as e:
        app.log("ota: cannot return to partition %s (%s)" % (fr[1], e))
        return False
    app.log("ota: firmware in %s failed on probation, booting %s again" % (fr[0], fr[1]))
    return True
