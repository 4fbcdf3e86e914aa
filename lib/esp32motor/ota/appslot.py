# Which app boots: the one deployed in /lib (or frozen), or an app bundle
# installed over the air into <storage>/ota/<slot>/. The choice is a key of
# the safe-mode boot record (boot.json), which is replaced with one rename,
# so a power cut at any byte leaves the old choice or the new one.
#
# An update boots once on probation (the record's "trial"). This module runs
# before the app's own code is imported, so it decides here: a trial that
# booted before and was never confirmed healthy (the app did not reach
# "serving", crashed, hung, or lost power) goes back to what ran before it.
# Only json, os and sys: nothing of the package may be imported before the
# slot is on sys.path (select() drops what was).
import json
import os
import sys

FILE = "boot.json"
OTA_DIR = "ota"


def _path(folder):
    return folder.rstrip("/") + "/" + FILE


def load(folder):
    # The boot record, or {}; a rename that could not replace the file (FAT)
    # leaves only the temporary copy.
    path = _path(folder)
    for name in (path, path + ".tmp"):
        try:
            with open(name) as f:
                rec = json.loads(f.read())
        except (OSError, ValueError):
            continue
        if isinstance(rec, dict):
            return rec
    return {}


def save(folder, rec):
    # Written whole to a temporary file, then renamed over the record.
    path = _path(folder)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(json.dumps(rec))
    try:
        os.rename(tmp, path)
    except OSError:  # FAT cannot rename over a file; load() reads the tmp copy
        try:
            os.remove(path)
        except OSError:
            pass
        os.rename(tmp, path)


def slot_dir(folder, slot):
    return "%s/%s/%s" % (folder.rstrip("/"), OTA_DIR, slot)


def decide(rec):
    # -> (record to store or None, on probation). Pure: the rules of a trial.
    t = rec.get("trial")
    if not isinstance(t, dict):
        return None, False
    new = dict(rec)
    if not t.get("booted"):
        t = dict(t)
        t["booted"] = True
        new["trial"] = t
        return new, True
    # It booted once and never said it was healthy: back to what ran before.
    del new["trial"]
    if t.get("kind") == "firmware":
        # the bootloader returns to the previous partition (app.py checks
        # it did); the bundle that ran with that firmware comes back too
        if t.get("app"):
            new["app"] = t["app"]
        else:
            new.pop("app", None)
        new["fw_rollback"] = [t.get("part"), t.get("was")]
    else:
        prev = rec.get("prev")
        if prev:
            new["app"] = prev
        else:
            new.pop("app", None)
        new.pop("prev", None)
    new["result"] = "rolled back from %s to %s: it did not reach serving on probation" % (
        t.get("version"), t.get("from"))
    new["running"] = False
    return new, False


def select(folder, log=print):
    # At boot: settle a trial, put the chosen bundle first on sys.path.
    # -> True when this boot runs an update on probation.
    rec = load(folder)
    new, trial = decide(rec)
    if new is not None:
        if not trial:
            log("ota: " + new["result"])
        try:
            save(folder, new)
        except OSError as e:
            log("ota: cannot write boot record (%s)" % e)
        rec = new
    slot = rec.get("app")
    if slot:
        d = slot_dir(folder, slot)
        try:
            os.stat(d + "/esp32motor")
        except OSError:
            log("ota: app bundle %s is missing, running the deployed app" % slot)
            d = None
        if d:
            sys.path.insert(0, d)
            # the package was imported from /lib to run this module: drop it
            for name in list(sys.modules):
                if name == "esp32motor" or name.startswith("esp32motor."):
                    del sys.modules[name]
    return trial


def plan(folder):
    # What a boot would run now: a change means new code (the simulator
    # then restarts its process, as a board's reset would).
    rec = load(folder)
    return rec.get("app"), "trial" in rec


def forget(folder):
    # A deploy by cable: the app it copied to /lib runs from now on (the
    # folders under ota/ go with the next update).
    rec = load(folder)
    new = dict(rec)
    for k in ("app", "prev", "trial", "updated"):
        new.pop(k, None)
    if new != rec:
        save(folder, new)


def start(folder="/"):
    # The entry the main.py of the releases before ota.start names
    # (`appslot.start()`): a firmware image replaces this package but never
    # main.py, so a board updated from one of them still boots (that main.py
    # keeps this module in the heap; a deploy by cable replaces it).
    from . import start as ota_start  # the face, loaded with this module

    ota_start(folder)
