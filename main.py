# Starts the firmware: the deployed app, or an update installed over WiFi
# (esp32motor/ota/__init__.py's start picks which, with ota/appslot.py).
# Ctrl-C stops the motors and returns to the REPL. A firmware image freezes
# this file (manifest.py); on stock MicroPython it is deployed, and no bundle
# replaces it, so it starts a package of an earlier release too (a firmware
# image rolled back to): theirs is started by appslot.start.
from esp32motor import ota

try:
    start = ota.start
except AttributeError:  # a package from before ota.start
    from esp32motor.ota.appslot import start
start()
