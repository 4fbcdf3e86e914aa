# Factory reset: every setting back to its default (WiFi credentials, API
# token, radio mode, timeouts, ...) in one atomic write, and the crash count
# cleared. The firmware stays, and so does what describes the hardware
# (motor_mode and board, written by the deploy tool): a board reset this way
# boots as it did when it was new. Loaded by commands/setup.py's
# factory_reset (and tools/sim.py --factory-reset).
KEEP = ("motor_mode", "board")


def reset(settings, boot):
    # -> the names kept. `settings` is the app's own store, so nothing that
    # still holds it can write an old value back before the reboot.
    kept = settings.reset(KEEP)
    if boot is not None:
        boot.leave()
    return kept
