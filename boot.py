# Runs on every reset, soft resets by mpremote included: keep it empty of
# anything that could block the REPL. main.py starts the firmware.
