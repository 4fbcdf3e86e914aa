# Safe mode: when the app keeps dying early, stop starting it, so the REPL
# and mpremote stay free to fix the cause. The boot record is a small file
# next to the settings (ota/appslot.py reads and replaces it, a cold call each
# time: its code is not heap while the app runs; the record also holds the
# over-the-air update's choice and probation), written only when it changes.
# This face (core) holds the boot record's decision; the app reads it at
# every boot. Parts, loaded on first use:
#   enter.py     what safe mode says and does, when it is entered
#   watchdog.py  the hardware watchdog, when the setting watchdog_s arms it
from .. import cold
from ..compat import const

CRASH_WINDOW_MS = const(60000)  # a crash later than this is not a boot loop
_CRASH_LIMIT = const(3)
_SLOT = "esp32motor.ota.appslot"  # the record's file: loaded for each read or write, then released

# Reset causes as the hardware layer names them. A power cut, brownout or the
# EN button ("power", "hard") never counts as a crash; a watchdog reset or a
# panic ("watchdog", "soft", "other") while the app was in its first 60 s does.
_NOT_CRASHES = ("power", "hard", "deepsleep")


class Boot:
    # The boot record: what the last boots did, and the decision from it.
    def __init__(self, folder, log=print):
        self.folder = folder
        self.log = log
        self.rec = cold(_SLOT, "load", folder)

    def start(self, cause, button):
        # -> the reason to enter safe mode, or None (the app runs).
        rec = self.rec
        crashes = rec.get("crashes", 0)
        last = rec.get("last")
        if rec.get("running") and cause not in _NOT_CRASHES:
            crashes += 1
            last = "reset by " + cause
        new = self._keep({"crashes": crashes, "running": False})
        if last:
            new["last"] = last
        why = None
        if button or crashes >= _CRASH_LIMIT:
            from .enter import reason  # loaded on first use: safe mode's texts

            why = reason(button, crashes, last)
        else:
            new["running"] = True
        self._save(new)
        return why

    def exited(self, crashed, uptime_ms, error=None):
        # Ctrl-C (mpremote's interrupt) and a requested reboot are not crashes.
        rec = self.rec
        new = self._keep({"crashes": rec.get("crashes", 0), "running": False})
        if rec.get("last"):
            new["last"] = rec["last"]
        if crashed and rec.get("running") and uptime_ms < CRASH_WINDOW_MS:
            new["crashes"] += 1
            new["last"] = type(error).__name__ if error is not None else "error"
        self._save(new)

    def healthy(self):
        # The app ran 60 s: the count starts again.
        self._save(self._keep({"crashes": 0, "running": False}))

    leave = healthy  # leaving safe mode clears the count the same way

    def _keep(self, new):
        # The update's keys (ota/appslot.py) ride along unchanged.
        for k in self.rec:
            if k not in ("crashes", "running", "last"):
                new[k] = self.rec[k]
        return new

    def update(self, **kw):
        # The update's keys (ota/): a value of None removes the key.
        new = dict(self.rec)
        for k, v in kw.items():
            if v is None:
                new.pop(k, None)
            else:
                new[k] = v
        self._save(new)

    saved = True  # the record in flash is self.rec (a failed write is tried again with the next)

    def _save(self, rec):
        if rec == self.rec and self.saved:
            return
        self.rec = rec
        self.saved = False
        try:
            cold(_SLOT, "save", self.folder, rec)
            self.saved = True
        except (OSError, MemoryError) as e:
            # A full or read-only flash, or a heap too short to load the
            # record's module, must not stop the boot or the running app.
            self.log("safe mode: cannot write boot record (%s)" % e)
