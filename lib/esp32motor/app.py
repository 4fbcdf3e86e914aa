# Wiring and lifecycle: builds the device state and the command layer on one
# board, drives the outputs for it, runs the tasks and the safety checks, and
# stops every output whenever the app ends. Safe mode, the watchdog and the
# battery sensor load on first use.
import asyncio
import sys

from . import console
from .board import from_settings
from .commands import Commands
from .compat import const, ticks_diff
from .settings import Settings
from .state import DeviceState

try:
    from gc import threshold as _gc_threshold  # MicroPython
except ImportError:  # CPython (the simulator): its collector works otherwise
    _gc_threshold = None

_MICROPYTHON = sys.implementation.name == "micropython"
_SAFETY_MS = const(100)  # resolution of the motor timeout
# MicroPython collects only when an allocation fails: by then it has swept
# the whole heap, and what is alive at that moment (requests in flight, the
# last telemetry states) lies spread over all of it, so the free heap comes
# in pieces (the soak on the unix port at the board's cap: a 1280-byte
# module load failed with 72 KB free). Collecting after every 8 KiB
# allocated keeps that in a narrow band and the rest of the heap in one
# piece, at a collection (a few ms on an ESP32) per 8 KiB. The soak reads it:
# its largest free block at its least was 3.4-6.4 KiB (32-bit) at 16 KiB in
# five runs, 6.4-8.2 KiB at 8 KiB in three, at the same ops per second.
GC_EVERY = const(8192)


class App:
    boot = None  # safety.Boot when run() started this app
    up = None    # asyncio.Event made by run(): every boot step done (booted())
    ota_last = None  # the last update's outcome this boot (ota/)
    ota_peak = 0     # the largest piece of the last upload held at once (ota/)
    ota_busy = None  # the upload being received: {"kind", "received", "total"} (ota/)
    _served = False
    takeover = None  # run(io) a console command left to take the console's stream
    i2c = display = st_bus = _done = exit_reason = failure = None
    watchdog_s = 0
    low_since = None  # when the battery went below the cutoff
    _cutoff = None    # battery.monitor.check, on boards with a battery sensor
    _active = False   # a motor runs: the driver is enabled

    def __init__(self, board, log=print):
        self.board = board
        self.log = log = console.Log(log)  # the console redraws its line around log lines
        self.settings = s = Settings(board.storage, log, board.factory_settings)
        try:
            cfg = from_settings(s, board.motor_mode)
        except (ValueError, TypeError) as e:  # e.g. a hand-edited "board" of the wrong shape
            from .board.overrides import fallback  # loaded on first use: rare

            cfg = fallback(s, board.motor_mode, log, e)
        self.cfg = cfg
        self.state = st = DeviceState(cfg.motor_ids)
        st.log = log
        st.radio_mode = s.get("radio_mode")
        # the app is the command layer's motors (apply) and servo (set_angle)
        self._bank = board.motor_bank(cfg)  # hw motor bank: apply(levels), enable(on), deinit()
        self._servo = board.servo_output(cfg)  # hw servo output: pulse_us(us), 0 releases
        self.commands = c = Commands(st, cfg, self, self, s, log)
        c.reboot_hook = self._request_reboot
        c.ticks = board.ticks_ms
        c.last_control_ms = board.ticks_ms()
        c.guard = self.guard
        if cfg.has_battery:
            # loaded on first use: only boards with a battery sensor cut off
            from .battery.monitor import check

            self._cutoff = check
        self._tasks = []
        self._waiting = ["radio"]  # boot steps left; see booted()

    # --- lifecycle ----------------------------------------------------
    async def run(self):
        # Returns "reboot" when a reboot was requested; raises on failure.
        if _gc_threshold is not None:
            # in a 64-bit port's larger objects (the unix port), as often as on a board
            _gc_threshold(GC_EVERY * 2 if sys.maxsize > 0x7FFFFFFF else GC_EVERY)
        self._done = asyncio.Event()
        self.up = asyncio.Event()
        self.log(self.commands.version())  # the boot log's first line
        spawn = self.spawn
        spawn(console.run, self)
        self._init_i2c()
        self._init_st()
        if self.cfg.has_battery:  # no task that would end at once
            if self.i2c is not None:
                self._waiting.append("battery")
            spawn(self._battery_task)
        spawn(self._safety)
        boot = self.boot
        if boot is not None:
            spawn(self._boot_ok)
            if "trial" in boot.rec or "fw_rollback" in boot.rec:
                # loaded on first use: an update on probation, or one that failed
                from .ota import status as ota

                if ota.firmware_rollback(self):
                    self.stop("reboot")
                elif "trial" in boot.rec:
                    self.state.probation = True
                    spawn(ota.probation, self)
        s = self.settings.get("watchdog_s")
        if s:
            # loaded on first use: the watchdog is off unless set
            from .safety.watchdog import arm

            arm(self, s)
        if self.display is not None:
            from . import display

            spawn(display.run, self)
        from . import radio

        spawn(radio.run, self)
        try:
            await self._done.wait()
        finally:
            for t in self._tasks:
                t.cancel()
            if _MICROPYTHON:
                # Its asyncio.run returns without running cancelled tasks to
                # their end: wait for them, so the HTTP listener has closed
                # its socket before an in-process restart listens again.
                for t in list(self._tasks):
                    try:
                        await t
                    except (asyncio.CancelledError, Exception):  # what ended it
                        pass
        return self.exit_reason

    def spawn(self, fn, *args):
        # Every task reports an escaping exception and stops the app. The
        # coroutine is made inside the task, so a task cancelled before its
        # first step (the app stopping during boot) leaves none un-awaited.
        t = asyncio.create_task(self._guard(fn, args))
        self._tasks.append(t)
        return t

    async def _guard(self, fn, args):
        try:
            await fn(*args)
        except asyncio.CancelledError:
            raise
        except Exception as e:
            self.log("task failed: " + repr(e))
            self.failure = e
            self.stop("error")
        t = asyncio.current_task()
        if t in self._tasks:  # a finished task would keep its frames
            self._tasks.remove(t)

    def booted(self, step):
        # A boot step is done: "radio" (HTTP or BLE serving), "st" (the boot
        # scan), "battery" (the first reading). With the last one the app is
        # up, and the console runs the lines typed (or piped) meanwhile.
        w = self._waiting
        if step in w:
            w.remove(step)
            if not w and self.up is not None:
                self.up.set()

    def stop(self, reason):
        self.exit_reason = reason
        if self._done:
            self._done.set()

    def _request_reboot(self, why):
        # The command layer's reboot_hook(why): why is logged there (and tests
        # record it). Loaded on first use: the app stops shortly after (reboot.py)
        from .reboot import later

        asyncio.create_task(later(self))

    def shutdown(self, reason="shutdown"):
        # Safe state before control returns to the REPL or the app restarts.
        for t in self._tasks:
            try:
                t.cancel()
            except RuntimeError:
                # MicroPython: Ctrl-C escaped the loop from inside this task,
                # which stays its current one ("can't cancel self"); the loop
                # is gone, so the task never runs again anyway.
                pass
        self._tasks = []
        try:
            self.commands.stop_motors(reason)
        finally:
            bank = self._bank
            bank.apply([(0, 0, 0)] * bank.count)
            bank.enable(False)
            self._active = False
            self.release()
            if self.st_bus is not None:
                self.st_bus.close()
                self.st_bus = None

    async def _boot_ok(self):
        # Polled so a simulated clock that jumps per sleep stays in order.
        from .safety import CRASH_WINDOW_MS

        board = self.board
        t0 = board.ticks_ms()
        while ticks_diff(board.ticks_ms(), t0) < CRASH_WINDOW_MS:
            await board.sleep_ms(1000)
        self.boot.healthy()

    # --- outputs, as the command layer drives them --------------------
    def apply(self, powers):
        # Power -100..100 to (duty_u16, in1, in2) per motor, every channel in
        # one call so a multi-motor update is never half done; 0 coasts.
        bank = self._bank
        active = any(powers)
        if active and not self._active:
            bank.enable(True)
        out = []
        for p in powers:
            out.append((p * 65535 // 100, 1, 0) if p > 0 else (-p * 65535 // 100, 0, 1) if p else (0, 0, 0))
        bank.apply(out)
        if not active and self._active:
            bank.enable(False)
        self._active = active

    def set_angle(self, angle):
        # 0..180 to a 500..2500 us pulse at 50 Hz.
        c = self.cfg
        self._servo.pulse_us(c.servo_min_us + (c.servo_max_us - c.servo_min_us) * angle // 180)

    def release(self):
        self._servo.pulse_us(0)

    # --- safety: stop on loss of control and the low-battery cutoff ---
    # Settings are read on every check, so a change (console, HTTP)
    # applies without a reboot.
    def guard(self, new):
        # Called by the command layer before any non-forced motor change.
        if self.state.low_battery and any(new):
            from .battery.monitor import refuse  # loaded: the cutoff is on

            refuse(self)

    def check(self):
        now = self.board.ticks_ms()
        cmd = self.commands
        limit = cmd.motor_timeout_ms()
        if limit and ticks_diff(now, cmd.last_control_ms) >= limit:
            # A client's request ends with its stop, or when it went quiet
            # while the motors were idle, so it never outlives the client.
            if any(self.state.motors):
                cmd.stop_motors("timeout")
            cmd.stop_lease()
        if self._cutoff:
            self._cutoff(self, now)

    async def _safety(self):
        # Wakes every _SAFETY_MS, or at the motor timeout's deadline when that
        # is sooner, so a timeout fires when due rather than up to a period late.
        board = self.board
        cmd = self.commands
        while True:
            self.check()
            wait = _SAFETY_MS
            limit = cmd.motor_timeout_ms()
            if limit and any(self.state.motors):
                left = limit - ticks_diff(board.ticks_ms(), cmd.last_control_ms)
                wait = max(1, min(wait, left))
            await board.sleep_ms(wait)

    # --- front ends started by the radio manager ----------------------
    def serving(self):
        # HTTP listens or BLE advertises: an update on probation proved itself.
        if self._served:
            return
        self._served = True
        boot = self.boot
        if boot is not None and "trial" in boot.rec:
            from .ota.status import confirm  # loaded on first use: only after an update

            confirm(self)

    def start_http(self):
        from . import http

        self.spawn(http.serve, self)
        if self.settings.get("bridge_port"):
            from . import bridge  # loaded only when the TCP bridge is on

            self.spawn(bridge.serve_tcp, self)

    def bridge_usb(self, baud):
        # `bridge usb` on the console: once its answer is out, the console task
        # hands its byte stream to the servo-bus bridge until that ends.
        from . import bridge

        self.takeover = lambda io: bridge.usb(self, io, baud)

    def start_mqtt(self):
        # With WiFi up: MQTT runs once a broker is set, now or later (no
        # reboot); mqtt/ loads only then (a board without a broker pays nothing).
        if self.settings.get("mqtt_host"):
            from . import mqtt

            self.spawn(mqtt.run, self)
        elif not self._mqtt_wait:
            self._mqtt_wait = True
            self.state.subscribe(self._mqtt_set)

    _mqtt_wait = False

    def _mqtt_set(self, topic):
        if topic == "settings" and self.settings.get("mqtt_host"):
            self.state.unsubscribe(self._mqtt_set)
            self._mqtt_wait = False
            self.start_mqtt()

    def start_ble(self):
        from . import ble

        self.spawn(ble.serve, self)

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
        c = self.commands
        # the C module's codec, or None: the Python one
        codec = self.board.st_codec()
        c.st = Driver(bus, self.log, codec)
        st = self.state
        st.st_impl = impl
        st.st_codec = "python" if codec is None else "c"
        st.st_errors = c.st.stats
        self.log("st3215: %s bus" % ("C module" if impl == "c" else "Python"))
        self._waiting.append("st")
        self.spawn(c.st_service, self.board.sleep_ms, self.booted)

    async def _battery_task(self):
        if self.cfg.has_battery and self.i2c is not None:
            # loaded on first use: only two_motor boards have the INA219;
            # four_motor builds report zeroes, as the seed says
            from .battery.monitor import poll

            await poll(self)


def boot_config(board):
    # The configuration the BOOT button is read with before an app starts
    # (its boot_pin): the stored one, else the defaults, since a broken store
    # must not keep the board from reaching safe mode.
    try:
        return from_settings(Settings(board.storage, _quiet, board.factory_settings), board.motor_mode)
    except Exception:
        from .board import BoardConfig

        return BoardConfig()


def _quiet(*args):
    pass  # the app's own read of the store reports what is wrong with it


def run(board, log=print):
    # The loop main.py and the simulator share: run, always leave outputs
    # safe, and restart on a requested reboot. Early crashes count towards
    # safe mode (safety/); Ctrl-C and reboots do not.
    from .safety import Boot

    boot = Boot(board.storage, log)
    while True:
        button = board.boot_button(boot_config(board))
        why = boot.start(board.reset_cause(), button)
        if why:
            # loaded on first use: safe mode's outputs off and explanation
            from .safety.enter import enter

            return enter(board, log, why, button)
        t0 = board.ticks_ms()
        app = None
        try:
            app = board.app = App(board, log)  # the board knows what runs on it (the simulator's SIGTERM)
            app.boot = boot
            if _MICROPYTHON:
                asyncio.new_event_loop()  # drop tasks a previous run left queued
            reason = asyncio.run(app.run())
        except BaseException as e:
            stopped = isinstance(e, (KeyboardInterrupt, SystemExit))
            try:
                if app is not None:
                    app.shutdown("ctrl-c" if isinstance(e, KeyboardInterrupt) else "terminated" if stopped else "error")
                    if app.watchdog_s:
                        from .safety.watchdog import warn  # loaded: it armed the watchdog

                        warn(app, log)
            finally:
                boot.exited(not stopped, ticks_diff(board.ticks_ms(), t0), e)
            raise
        crashed = reason == "error" and app.failure is not None
        try:
            app.shutdown(reason or "shutdown")
        finally:
            boot.exited(crashed, ticks_diff(board.ticks_ms(), t0), app.failure)
        if crashed:
            if app.watchdog_s:
                from .safety.watchdog import warn  # loaded: it armed the watchdog

                warn(app, log)
            raise app.failure
        if reason != "reboot":
            return reason
        board.reset()
