# Entering safe mode: why, every motor input driven low, the explanation.
# Loaded on first use (safemode.on_boot, app.run).
LEAVE_HINT = "import esp32motor.main as m; m.leave_safe_mode()"


def reason(button, crashes, last):
    if button:
        return "the BOOT button was held at reset"
    return "the app crashed within 60 s of boot on %d boots in a row (last: %s)" % (crashes, last)


def explain(why, hint=LEAVE_HINT):
    return [
        "SAFE MODE: " + why + ".",
        "The app is not running and the motors are off; the REPL and mpremote are free.",
        "Fix the cause (settings are in settings.json), then leave safe mode with:",
        "  " + hint,
    ]


def enter(board, log, why):
    # Safe mode starts no app, but still drives every motor input low.
    try:
        from .board import from_settings
        from .settings import Settings

        board.motor_bank(from_settings(Settings(board.storage, log), board.motor_mode)).deinit()
    except Exception as e:  # the configuration may be what crashes the app
        log("safe mode: motor pins left at reset state (%s)" % e)
    for line in explain(why, getattr(board, "leave_hint", LEAVE_HINT)):
        log(line)
    return "safe-mode"
