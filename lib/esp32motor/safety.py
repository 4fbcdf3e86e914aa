# Stop on loss of control and the low-battery cutoff. Settings are read on
# every check, so a change (console, HTTP) applies without a reboot.
from . import battery, state as topics
from .compat import const, ticks_diff
from .errors import CommandError

_LOW_FOR_MS = const(5000)     # below the threshold this long -> cutoff
_RECOVER_MV = const(300)      # back above threshold + this -> motors allowed
_PERIOD_MS = const(100)      # resolution of the motor timeout


class Safety:
    def __init__(self, app):
        self.app = app
        self.cmd = app.commands
        self.state = app.state
        self.settings = app.settings
        self.clock = app.board.ticks_ms
        self._low_since = None
        self.cmd.guard = self.guard

    def guard(self, new):
        # Called by the command layer before any non-forced motor change.
        if self.state.low_battery and any(new):
            th = self.settings.get("low_battery_mv")
            raise CommandError(
                "Battery low (%s V, cutoff %s V): motors stay off until it reads %s V"
                % (battery.format_volts(self.state.battery_mv), battery.format_volts(th),
                   battery.format_volts(th + _RECOVER_MV)),
                409,
            )

    def check(self):
        now = self.clock()
        self._check_timeout(now)
        self._check_battery(now)

    def _check_timeout(self, now):
        limit = self.cmd.motor_timeout_ms()
        if not limit or ticks_diff(now, self.cmd.last_control_ms) < limit:
            return
        # A client's request ends with its stop, or when it went quiet while
        # the motors were idle, so it never outlives the client.
        self.cmd.lease_ms = 0
        if any(self.state.motors):
            self.cmd.stop_motors("timeout")

    def _check_battery(self, now):
        st = self.state
        th = self.settings.get("low_battery_mv")
        mv = st.battery_mv
        if not self.app.cfg.has_battery or not th or not mv:
            # No cutoff: four_motor, turned off, or no reading (INA219 absent).
            self._low_since = None
            if st.low_battery:
                self._set_low(False)
            return
        if st.low_battery:
            if mv >= th + _RECOVER_MV:
                self._set_low(False)
                self.app.log("battery: %s V, motors allowed again" % battery.format_volts(mv))
            return
        if mv >= th:
            self._low_since = None
        elif self._low_since is None:
            self._low_since = now
        elif ticks_diff(now, self._low_since) >= _LOW_FOR_MS:
            self._low_since = None
            self._set_low(True)
            self.app.log("battery: %s V below %s V for 5 s" % (battery.format_volts(mv), battery.format_volts(th)))
            self.cmd.stop_motors("low battery")

    def _set_low(self, on):
        self.state.low_battery = on
        self.state.notify(topics.BATTERY)

    async def run(self):
        board = self.app.board
        while True:
            self.check()
            await board.sleep_ms(_PERIOD_MS)


async def feed_watchdog(board, wdt, seconds):
    # Fed from the event loop, so a blocked loop lets the watchdog reset.
    period = min(1000, seconds * 250)
    while True:
        wdt.feed()
        await board.sleep_ms(period)
