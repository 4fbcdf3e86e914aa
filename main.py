# Starts the firmware; Ctrl-C stops the motors and returns to the REPL.
from esp32motor import main

main.start()
