# Starts the firmware: the deployed app, or an update installed over WiFi
# (esp32motor/appslot.py picks which). Ctrl-C stops the motors and returns
# to the REPL.
from esp32motor import appslot

appslot.start()
