# Wiring and lifecycle: builds the device state, the command layer and the
# tasks on one board, and stops every output whenever the app ends.
import asyncio
import sys

from . import board as board_mod
from .battery import percentage, read_mv
from .commands import Commands
from .compat import ticks_diff
from .motors import Motors
from .servo import Servo
from .settings import Settings
from .state import BATTERY, DeviceState
from . import console

_BATTERY_PERIOD_MS = 1000
_MICROPYTHON = sys.implementation.name == "micropython"


class App:
    def __init__(self, board, log=print):
        self.board = board
        self.log = log = console.Log(log)  # the console redraws its line around log lines
        self.settings = Settings(board.storage, log, getattr(board, "factory_settings", None))
        try:
            cfg = board_mod.from_settings(self.settings, board.motor_mode)
        except (ValueError, TypeError) as e:  # e.g. a hand-edited "board" of the wrong shape
            log("board: invalid configuration (%s), using defaults" % e)
            # the build's motor mode stays; only the pin overrides are dropped
            cfg = board_mod.BoardConfig(self.settings.get("motor_mode") or board.motor_mode or board_mod.default_mode())
        self.cfg = cfg
        self.state = DeviceState(cfg.motor_ids)
        self.state.log = log
        self.state.radio_mode = self.settings.get("radio_mode")
        self.motors = Motors(board.motor_bank(cfg))
        self.servo = Servo(board.servo_output(cfg), cfg.servo_min_us, cfg.servo_max_us)
        self.commands = Commands(self.state, cfg, self.motors, self.servo, self.settings, log)
        self.commands.reboot_hook = self._request_reboot
        self.commands.ticks = board.ticks_ms
        self.commands.last_control_ms = board.ticks_ms()
        from .safety import Safety

        self.safety = Safety(self)
        self.boot = None  # safemode.Boot when run() started this app
        self.i2c = None
        self.display = None
        self._tasks = []
        self._done = None
        self.exit_reason = None

    # --- lifecycle ----------------------------------------------------
    async def run(self):
        # Returns "reboot" when a reboot was requested; raises on failure.
        self._done = asyncio.Event()
        self.spawn(console.run(self))
        self._init_i2c()
        self._init_st()
        self.spawn(self._battery_task())
        self.spawn(self.safety.run())
        if self.boot is not None:
            self.spawn(self._boot_ok())
        self._arm_watchdog()
        if self.display is not None:
            from .display import Display

            self.spawn(Display(self).run())
        from .radio import Radio

        self.radio = Radio(self)
        self.spawn(self.radio.run())
        try:
            await self._done.wait()
        finally:
            for t in self._tasks:
                t.cancel()
        return self.exit_reason

    def spawn(self, coro):
        # Every task reports an escaping exception and stops the app.
        t = asyncio.create_task(self._guard(coro))
        self._tasks.append(t)
        return t

    async def _guard(self, coro):
        try:
            await coro
        except asyncio.CancelledError:
            raise
        except Exception as e:
            self.log("task failed: " + repr(e))
            self.failure = e
            self.stop("error")

    failure = None

    def stop(self, reason):
        self.exit_reason = reason
        if self._done:
            self._done.set()

    def _request_reboot(self, why):
        # Give the answer (HTTP response, console line) time to go out first.
        async def later():
            await self.board.sleep_ms(200)
            self.stop("reboot")

        asyncio.create_task(later())

    def shutdown(self, reason="shutdown"):
        # Safe state before control returns to the REPL or the app restarts.
        for t in self._tasks:
            t.cancel()
        self._tasks = []
        try:
            self.commands.stop_motors(reason)
        finally:
            self.motors.shutdown()
            self.servo.release()
            if self.st_bus is not None:
                self.st_bus.close()
                self.st_bus = None

    async def _boot_ok(self):
        # Polled so a simulated clock that jumps per sleep stays in order.
        from .safemode import CRASH_WINDOW_MS

        t0 = self.board.ticks_ms()
        while ticks_diff(self.board.ticks_ms(), t0) < CRASH_WINDOW_MS:
            await self.board.sleep_ms(1000)
        self.boot.healthy()

    def _arm_watchdog(self):
        s = self.settings.get("watchdog_s")
        if s:
            from .safety import feed_watchdog

            self.spawn(feed_watchdog(self.board, self.board.watchdog(s), s))
            self.watchdog_s = s
            self.log("watchdog: armed, %d s (cannot be disarmed until the next reset)" % s)

    watchdog_s = 0

    # --- front ends started by the radio manager ----------------------
    def start_http(self):
        from . import http_api

        self.spawn(http_api.serve(self))

    def start_ble(self):
        from . import ble_gatt

        self.spawn(ble_gatt.serve(self))

    # --- board parts ----------------------------------------------------
    def _init_i2c(self):
        try:
            self.i2c = self.board.i2c(self.cfg)
            self.display = self.board.display(self.cfg, self.i2c)
        except OSError as e:
            self.log("i2c: unavailable (%s)" % e)
        if self.display is None:
            self.log("display: no SSD1306 found, running without it")

    def _init_st(self):
        # ST3215 bus: the C module or its Python twin (logged once, in /state).
        try:
            bus, impl = self.board.st_bus(self.cfg)
        except (OSError, ValueError) as e:
            self.log("st3215: bus unavailable (%s)" % e)
            return
        from .st3215.driver import Driver

        self.st_bus = bus
        self.commands.st = Driver(bus, self.log)
        self.state.st_impl = impl
        self.state.st_errors = self.commands.st.stats
        self.log("st3215: %s bus" % ("C module" if impl == "c" else "Python"))
        self.spawn(self.commands.st_service(self.board.sleep_ms))

    st_bus = None

    async def _battery_task(self):
        st = self.state
        if not self.cfg.has_battery or self.i2c is None:
            return  # four_motor builds report zeroes, as the seed says
        warned = False
        while True:
            try:
                mv = read_mv(self.i2c, self.cfg.ina219_addr)
            except OSError:
                mv = 0
                if not warned:
                    self.log("battery: INA219 not answering")
                    warned = True
            pct = percentage(mv) if mv else 0
            if mv != st.battery_mv or pct != st.battery_pct:
                st.battery_mv, st.battery_pct = mv, pct
                st.notify(BATTERY)
            await self.board.sleep_ms(_BATTERY_PERIOD_MS)


def run(board, log=print):
    # The loop main.py and the simulator share: run, always leave outputs
    # safe, and restart on a requested reboot. Early crashes count towards
    # safe mode (safemode.py); Ctrl-C and reboots do not.
    from .safemode import LEAVE_HINT, Boot, explain

    boot = Boot(board.storage, log)
    while True:
        why = boot.start(board.reset_cause(), board.boot_button())
        if why:
            _outputs_off(board, log)
            for line in explain(why, getattr(board, "leave_hint", LEAVE_HINT)):
                log(line)
            return "safe-mode"
        t0 = board.ticks_ms()
        app = None
        try:
            app = App(board, log)
            app.boot = boot
            if _MICROPYTHON:
                asyncio.new_event_loop()  # drop tasks a previous run left queued
            reason = asyncio.run(app.run())
        except BaseException as e:
            stopped = isinstance(e, (KeyboardInterrupt, SystemExit))
            try:
                if app is not None:
                    app.shutdown("ctrl-c" if isinstance(e, KeyboardInterrupt) else "terminated" if stopped else "error")
                    _watchdog_warning(app, log)
            finally:
                boot.exited(not stopped, ticks_diff(board.ticks_ms(), t0), e)
            raise
        crashed = reason == "error" and app.failure is not None
        try:
            app.shutdown(reason or "shutdown")
        finally:
            boot.exited(crashed, ticks_diff(board.ticks_ms(), t0), app.failure)
        if crashed:
            _watchdog_warning(app, log)
            raise app.failure
        if reason != "reboot":
            return reason
        board.reset()


def _outputs_off(board, log):
    # Safe mode starts no app, but still drives every motor input low.
    try:
        from .settings import Settings

        cfg = board_mod.from_settings(Settings(board.storage, log), board.motor_mode)
        board.motor_bank(cfg).deinit()
    except Exception as e:  # the configuration may be what crashes the app
        log("safe mode: motor pins left at reset state (%s)" % e)


def _watchdog_warning(app, log):
    if app.watchdog_s:
        log("watchdog: still armed, the board resets in %d s (set watchdog_s 0 and reboot to keep the REPL)"
            % app.watchdog_s)
