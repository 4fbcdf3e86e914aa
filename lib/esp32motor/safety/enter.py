# Entering safe mode: why, every motor input driven low, the explanation.
# Loaded on first use (safety.Boot.start, app.run).
LEAVE_HINT = "import esp32motor.main as m; m.leave_safe_mode()"
RELEASE_HINT = "press reset (EN) without holding BOOT, or: " + LEAVE_HINT


def reason(button, crashes, last):
    if button:
        return "the BOOT button was held at reset"
    return "the app crashed within 60 s of boot on %d boots in a row (last: %s)" % (crashes, last)


def explain(why, hint=LEAVE_HINT, button=False):
    # A held button needs only a reset without it; a crash needs its cause
    # fixed first (the error is named above; a bad stored setting is in
    # settings.json).
    return [
        "SAFE MODE: " + why + ".",
        "The app is not running and the motors are off; the REPL and mpremote are free.",
        "To start the app again:" if button else
        "Fix the cause (for a bad stored setting: settings.json), then leave safe mode with:",
        "  " + hint,
    ]


def enter(board, log, why, button=False):
    # Safe mode starts no app, but still drives every motor input low.
    try:
        from ..board import from_settings
        from ..settings import Settings

        board.motor_bank(from_settings(Settings(board.storage, log), board.motor_mode)).deinit()
    except Exception as e:  # the configuration may be what crashes the app
        log("safe mode: motor pins left at reset state (%s)" % e)
    hint = (board.release_hint or RELEASE_HINT) if button else (board.leave_hint or LEAVE_HINT)
    for line in explain(why, hint, button):
        log(line)
    return "safe-mode"
