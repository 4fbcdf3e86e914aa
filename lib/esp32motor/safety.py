# Stop on loss of control and the low-battery cutoff. Settings are read on
# every check, so a change (console, HTTP) applies without a reboot.
from .compat import const, ticks_diff

_PERIOD_MS = const(100)      # resolution of the motor timeout


class Safety:
    def __init__(self, app):
        self.app = app
        self.cmd = app.commands
        self.state = app.state
        self.settings = app.settings
        self.low_since = None  # when the battery went below the cutoff
        self.battery = None
        if app.cfg.has_battery:
            # loaded on first use: only boards with a battery sensor cut off
            from .battery_watch import check

            self.battery = check
        self.cmd.guard = self.guard

    def guard(self, new):
        # Called by the command layer before any non-forced motor change.
        if self.state.low_battery and any(new):
            from .battery_watch import refuse  # loaded: the cutoff is on

            refuse(self)

    def check(self):
        now = self.app.board.ticks_ms()
        cmd = self.cmd
        limit = cmd.motor_timeout_ms()
        if limit and ticks_diff(now, cmd.last_control_ms) >= limit:
            # A client's request ends with its stop, or when it went quiet
            # while the motors were idle, so it never outlives the client.
            cmd.lease_ms = 0
            if any(self.state.motors):
                cmd.stop_motors("timeout")
        if self.battery:
            self.battery(self, now)

    async def run(self):
        board = self.app.board
        while True:
            self.check()
            await board.sleep_ms(_PERIOD_MS)
