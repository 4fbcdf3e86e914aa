# Starts the firmware: the deployed app, or an update installed over WiFi
# (esp32motor/ota/appslot.py picks which). Ctrl-C stops the motors and returns
# to the REPL.
from esp32motor import ota

ota.start()
