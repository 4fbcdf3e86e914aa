# The hardware watchdog (setting watchdog_s; off by default): loaded on first
# use, when the app arms it.


async def feed_watchdog(board, wdt, seconds):
    # Fed from the event loop, so a blocked loop lets the watchdog reset.
    period = min(1000, seconds * 250)
    while True:
        wdt.feed()
        await board.sleep_ms(period)


def arm(app, seconds):
    app.spawn(feed_watchdog, app.board, app.board.watchdog(seconds), seconds)
    app.watchdog_s = seconds
    app.log("watchdog: armed, %d s (cannot be disarmed until the next reset)" % seconds)


def warn(app, log):
    # After the app stopped with an error or Ctrl-C: the board still resets.
    log("watchdog: still armed, the board resets in %d s (set watchdog_s 0 and reboot to keep the REPL)"
        % app.watchdog_s)
