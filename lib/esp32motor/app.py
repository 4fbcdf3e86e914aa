# Wiring and lifecycle: builds the device state, the command layer and the
# tasks on one board, and stops every output whenever the app ends.
import asyncio
import sys

from . import board as board_mod
from .battery import percentage, read_mv
from .commands import Commands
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
        except ValueError as e:
            log("board: invalid configuration (%s), using defaults" % e)
            cfg = board_mod.BoardConfig(board_mod.default_mode())
        self.cfg = cfg
        self.state = DeviceState(cfg.motor_ids)
        self.state.radio_mode = self.settings.get("radio_mode")
        self.motors = Motors(board.motor_bank(cfg))
        self.servo = Servo(board.servo_output(cfg), cfg.servo_min_us, cfg.servo_max_us)
        self.commands = Commands(self.state, cfg, self.motors, self.servo, self.settings, log)
        self.commands.reboot_hook = self._request_reboot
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
        self.spawn(self._battery_task())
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
    # safe, and restart on a requested reboot.
    while True:
        app = App(board, log)
        if _MICROPYTHON:
            asyncio.new_event_loop()  # drop tasks a previous run left queued
        try:
            reason = asyncio.run(app.run())
        except BaseException as e:
            if isinstance(e, KeyboardInterrupt):
                app.shutdown("ctrl-c")
            elif isinstance(e, SystemExit):
                app.shutdown("terminated")
            else:
                app.shutdown("error")
            raise
        app.shutdown(reason or "shutdown")
        if reason == "error" and app.failure is not None:
            raise app.failure
        if reason != "reboot":
            return reason
        board.reset()
