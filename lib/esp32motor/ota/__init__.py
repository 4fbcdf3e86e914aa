# Updates over WiFi (README "Updates over WiFi"). This face imports nothing at
# module level: main.py runs its start() before the app's package is chosen.
# Its parts:
#   appslot.py   which app boots and the boot record: the boot's choice
#                (start), then a cold call for each read or write of the
#                record (safety/), so its code is not heap while the app runs
#   status.py    status, probation, confirm and rollback: GET /ota, the console's
#                `ota`, the first boot after an update
#   receive.py   the upload: manifest, checks, bundles (an upload loads it)
#   format.py    the signed container format (with receive; the host's
#                tools/ota.py builds bundles with it)
#   firmware.py  firmware images into the next OTA partition (a firmware upload)


def start(folder="/"):
    # main.py: the board's entry point.
    guard(_start_app, _reset, choose(folder))


def choose(folder, log=print):
    # The slot's choice, then its module is forgotten (the app loads it again
    # to write the boot record). -> True when this boot runs an update on
    # probation. (The simulator boots through it too, with its own log.)
    import sys

    from . import appslot

    trial = appslot.select(folder, log)
    sys.modules.pop(appslot.__name__, None)
    globals().pop("appslot", None)
    return trial


def guard(start, reset, trial, log=print):
    # Runs the app; a crash of an update on probation resets the board at
    # once, so the next boot rolls back without anyone pressing a button.
    try:
        return start()
    except Exception as e:
        if trial:
            log("ota: the update failed on probation (%r); resetting to roll back" % e)
            reset()
        raise


def _reset():
    import machine  # the hardware layer may be what failed to import

    machine.reset()


def _start_app():
    from esp32motor import main  # the chosen app's (select put it first on sys.path)

    main.start()
