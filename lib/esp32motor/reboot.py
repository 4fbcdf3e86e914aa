# A requested reboot (the `reboot` command, a radio mode change): loaded on
# first use by App.request_reboot.


async def later(app):
    # Give the answer (HTTP response, console line) time to go out first.
    await app.board.sleep_ms(200)
    app.stop("reboot")
