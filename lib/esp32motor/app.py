# Lifecycle: the app on one board while it runs: its tasks and the safety
# checks, the outputs as the command layer drives them, stopping every output
# whenever the app ends, and the loop that restarts it on a reboot (run).
# Building it and starting its parts and tasks, once per boot, is wiring.py's
# (a cold module: loaded for the build and the start, then released). Safe
# mode, the watchdog and the battery sensor load on first use.
import asyncio
import sys

from . import cold
from .compat import const, ticks_diff

try:
    from gc import threshold as _gc_threshold  # MicroPython
except ImportError:  # CPython (the simulator): its collector works otherwise
    _gc_threshold = None

_MICROPYTHON = sys.implementation.name == "micropython"
_WIRING = "esp32motor.wiring"  # cold: loaded for each call, then released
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
    cutoff = None    # battery.monitor.check, on boards with a battery sensor
    _active = False   # a motor runs: the driver is enabled

    def __init__(self, board, log=print):
        # The settings, the board's configuration, the state, the command
        # layer and the outputs (wiring.py's build).
        cold(_WIRING, "build", self, board, log)
        self._tasks = []
        self.waiting = ["radio"]  # boot steps left; see booted()

    # --- lifecycle ----------------------------------------------------
    async def run(self):
        # Returns "reboot" when a reboot was requested; raises on failure.
        if _gc_threshold is not None:
            # in a 64-bit port's larger objects (the unix port), as often as on a board
            _gc_threshold(GC_EVERY * 2 if sys.maxsize > 0x7FFFFFFF else GC_EVERY)
        self._done = asyncio.Event()
        self.up = asyncio.Event()
        cold(_WIRING, "start", self)  # the board parts and every task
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
        w = self.waiting
        if step in w:
            w.remove(step)
            if not w and self.up is not None:
                self.up.set()

    def stop(self, reason):
        self.exit_reason = reason
        if self._done:
            self._done.set()

    def request_reboot(self, why):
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
            bank = self.bank
            bank.apply([(0, 0, 0)] * bank.count)
            bank.enable(False)
            self._active = False
            self.release()
            if self.st_bus is not None:
                self.st_bus.close()
                self.st_bus = None

    async def boot_ok(self):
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
        bank = self.bank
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
        self.servo_out.pulse_us(c.servo_min_us + (c.servo_max_us - c.servo_min_us) * angle // 180)

    def release(self):
        self.servo_out.pulse_us(0)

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
        if self.cutoff:
            self.cutoff(self, now)

    async def safety_task(self):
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

    async def bridge_usb(self, baud):
        # `bridge usb` on the console -> the baud rate: the bridge loads
        # before the bus is taken (a load a short heap refuses takes nothing),
        # then once the answer is out the console task hands its byte stream
        # to the servo-bus bridge until that ends.
        from . import bridge

        baud = await self.commands.bridge_begin("usb", baud)
        self.takeover = lambda io: bridge.usb(self, io, baud)
        return baud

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

    async def battery_task(self):
        if self.cfg.has_battery and self.i2c is not None:
            # loaded on first use: only two_motor boards have the INA219;
            # four_motor builds report zeroes, as the seed says
            from .battery.monitor import poll

            await poll(self)


def boot_config(board):
    # The configuration the BOOT button is read with before an app starts
    # (wiring.py's boot_config).
    return cold(_WIRING, "boot_config", board)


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
