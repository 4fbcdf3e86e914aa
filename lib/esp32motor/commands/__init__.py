# The command layer: every front end (HTTP, WebSocket, BLE, console) calls
# these, and validation lives only here. A rejected command changes nothing.
# This face holds the hot verbs (motors, control, PWM servo, snapshot, the
# ST3215 boot scan and telemetry). Parts, each loaded by the first call of one
# of its commands (the forwarding stubs at the end of Commands):
#   st.py       the ST3215 verbs (ping, move, torque, state, mode, wheel, calibrate)
#   setup.py    settings, WiFi, radio mode, reboot, factory reset, a servo's
#               new id, telemetry's settings
#   bridge.py   whether the servo bus may be bridged, and taking it (its end,
#               bridge_end, is here: it must load nothing)
#   factory.py  the factory reset's store rewrite (loaded by setup.py's factory_reset)
from .. import VERSION, battery, cold
from ..compat import const, mem_free, ticks_diff, ticks_ms
from ..errors import CommandError
from ..parse import id_list, parse_int

ST_SCAN_FROM = const(1)  # the scan range when none is given (BLE's 0 bytes too)
ST_SCAN_TO = const(20)
_TELEMETRY_GAP_MS = const(2)  # the least idle time after each telemetry cycle
# Settings read only at boot; the rest (motor_timeout_ms, low_battery_mv,
# ble_disconnect_stop, api_token, ...) apply at once.
_SETUP = "esp32motor.commands.setup"  # cold parts: released after each call
_BRIDGE = "esp32motor.commands.bridge"
AT_BOOT = ("wifi_ssid", "wifi_password", "radio_mode", "motor_mode", "hostname", "watchdog_s", "bridge_port")


def number(value, kind, lo, hi, what):
    # Text from HTTP/console goes through the Rust-exact parser; ints from
    # BLE frames are range-checked the same way. The error names the range.
    if isinstance(value, str):
        value = parse_int(value, kind)
    elif isinstance(value, bool) or not isinstance(value, int):
        value = None
    if value is None or value < lo or value > hi:
        raise CommandError("%s must be between %d and %d" % (what, lo, hi))
    return value


LOCAL = "local"  # who, for callers that name none (tests, tools)
HELD = "Another client holds motor control: only it can send heartbeats or change its timeout (any client can drive or stop)"


def st_id(value):
    return number(value, "u8", 1, 253, "ST3215 id")


class Commands:
    def __init__(self, state, cfg, motors, servo, settings, log=print):
        self.state = state
        self.cfg = cfg
        self.motors = motors
        self.servo = servo
        self.settings = settings
        self.log = log
        self.reboot_hook = None  # set by the app: schedules a reboot
        self.boot_ms = ticks_ms()  # uptime in snapshot()
        self.guard = None        # optional check(new_powers) that may refuse
        self.ticks = ticks_ms    # the app sets the board's clock
        # Control (README "Who holds control"): the client that last set a
        # motor holds it; its motor commands and heartbeats refresh the
        # lease, reads never do; only it changes or ends its timeout request;
        # a stop from anyone ends that request; the stored setting is the floor.
        self.holder = None       # who: "console", "ble", "http <ip>[ <client>]", a ws.Client
        self.last_control_ms = self.ticks()  # the holder's last motor command or heartbeat
        self.lease_ms = 0        # timeout the holder asked for (heartbeat), not stored

    # --- motors -------------------------------------------------------
    def motor_index(self, mid):
        ids = self.state.motor_ids
        if isinstance(mid, str) and len(mid) == 1:
            if mid in ids:
                return ids.index(mid)
            if mid in "abcd":
                raise CommandError(
                    "Motor '%s' is not available in the %s build (motors: %s)"
                    % (mid, self.cfg.motor_mode, ", ".join(ids))
                )
        raise CommandError("Invalid motor id (motors: %s)" % ", ".join(ids))

    def set_motors(self, values, check=True, who=LOCAL):
        # values: {motor_id: power}, only these change, or every motor's
        # power in order (BLE frames, console `m`); all at once. check=False:
        # stop_motors, never refused. `who` takes control; an empty dict is
        # a read (GET /motors with no motor): it changes and refreshes nothing.
        st = self.state
        new = list(st.motors)
        if not values and isinstance(values, dict):
            return new
        if isinstance(values, dict):
            for mid, power in values.items():
                new[self.motor_index(mid)] = number(power, "i8", -100, 100, "Power")
        elif len(values) != len(new):
            raise CommandError("Need %d motor powers" % len(new))
        else:
            new = [number(p, "i8", -100, 100, "Power") for p in values]
        if check and self.guard:
            self.guard(new)
        self.motors.apply(new)
        if check:
            self.holder = who
            self.last_control_ms = self.ticks()
            if not any(new):
                self.lease_ms = 0  # a stop (from anyone) ends a timeout request
        changed = new != st.motors
        st.motors = new
        if changed:
            st.notify("motors")
        return new

    def set_named_motors(self, msg, who=LOCAL):
        # A JSON object's motors (WebSocket, MQTT), as /motors: only the ids
        # it names change, all at once; the answer has null for the others.
        ids = self.state.motor_ids
        values = {}
        for m in ids:
            if m in msg:
                values[m] = msg[m]
        new = self.set_motors(values, True, who)
        r = {}
        for i, m in enumerate(ids):
            r[m] = new[i] if m in values else None
        return r

    def set_motor(self, mid, power, who=LOCAL):
        i = self.motor_index(mid)  # the id is checked before the power
        return self.set_motors({mid: power}, True, who)[i]

    def set_all_motors(self, power, who=LOCAL):
        return self.set_motors([power] * len(self.state.motors), True, who)[0]

    def stop_motors(self, reason):
        # Forced stop (loss of control, shutdown): never refused; control is
        # free afterwards.
        self.stop_lease()
        self.state.last_stop = reason
        was_moving = any(self.state.motors)
        self.set_motors([0] * len(self.state.motors), False)
        if was_moving:
            self.log("motors stopped: " + reason)
        self.state.notify("stop")

    def heartbeat(self, timeout_ms=None, who=LOCAL):
        # The holder says it is still in control; it may ask for a motor
        # timeout for its session (0 ends the request). Not stored in flash.
        # With nobody in control (motors idle) a heartbeat takes it.
        if self.holder is not None and self.holder != who:
            raise CommandError(HELD, 409)
        lease = self.lease_ms if timeout_ms is None else number(timeout_ms, "u32", 0, 600000, "timeout_ms")
        self.holder = who
        self.lease_ms = lease
        self.last_control_ms = self.ticks()
        return {"ok": True, "timeout_ms": self.motor_timeout_ms()}

    def let_go(self, who, reason):
        # A client's connection ended (a WebSocket closed): if it held
        # control, its motors stop and its timeout request ends.
        if who is not None and who == self.holder:
            if any(self.state.motors):
                self.stop_motors(reason)
            self.stop_lease()

    def stop_lease(self):
        # Nobody in control, no timeout request.
        self.holder = None
        self.lease_ms = 0

    def motor_timeout_ms(self):
        # The shorter of the stored setting and a client's request; 0 = off.
        a = self.settings.get("motor_timeout_ms")
        b = self.lease_ms
        if a and b:
            return min(a, b)
        return a or b

    # --- PWM servo ----------------------------------------------------
    def set_servo(self, angle):
        a = number(angle, "u8", 0, 180, "Angle")
        self.servo.set_angle(a)
        self.state.servo_angle = a
        self.state.notify("servo")
        return a

    # --- battery, config, snapshot ------------------------------------
    def battery(self):
        # Every interface's reading; zeroes in four_motor builds, as the seed says.
        mv, pct = (self.state.battery_mv, self.state.battery_pct) if self.cfg.has_battery else (0, 0)
        return {"voltage": battery.format_volts(mv), "voltage_mv": mv, "percentage": pct}

    def config(self):
        return {
            "motor_mode": self.cfg.motor_mode,
            "motor_count": self.cfg.motor_count,
            "motors": list(self.state.motor_ids),
        }

    def version(self):
        # The firmware and what it runs on: "esp32motor 0.1.0 (MicroPython 1.28.0, four_motor)".
        import sys

        impl = sys.implementation
        v = impl.version
        name = {"micropython": "MicroPython", "cpython": "CPython"}.get(impl.name, impl.name)
        rel = ".".join(str(n) for n in v[:3])
        if impl.name == "micropython" and len(v) > 3 and v[3]:
            rel += "-" + v[3]  # a preview build, not yet the release it names
        return "esp32motor %s (%s %s, %s)" % (VERSION, name, rel, self.cfg.motor_mode)

    def snapshot(self):
        # Everything at once: GET /state, WebSocket pushes, console, BLE.
        st = self.state
        tele = {}
        for sid, v in st.st_telemetry.items():
            tele[str(sid)] = v  # JSON object keys are text
        return {
            "config": self.config(),
            "motors": st.motor_dict(),
            "servo": {"angle": st.servo_angle},
            "battery": self.battery(),
            "radio": {"mode": st.radio_mode, "active": st.radio_active,
                      "wifi": st.wifi_status, "ip": st.ip},
            "st": {"ids": list(st.st_ids), "bus": st.st_impl, "codec": st.st_codec, "telemetry": tele,
                   "errors": dict(st.st_errors), "poll": self.st_poll(), "bridge": st.bridge},
            "last_stop": st.last_stop,
            "low_battery": st.low_battery,
            "uptime_ms": ticks_diff(ticks_ms(), self.boot_ms),
            "free_heap": mem_free(),
            "version": VERSION,
            "probation": st.probation,  # an update's first boot (README "Updates over WiFi")
        }

    def st_poll(self):
        # Telemetry: {"ms": period (0 = off), "ids": the servos it reads,
        # "hz": achieved cycles per second, "max_hz": what the wire allows}.
        ms = self.settings.get("st_telemetry_ms")
        ids = self._polled() if self.st is not None else []
        n = len(ids)
        # a request of 7 + n bytes per 16 servos, n replies of 6 + 15 bytes; 10 bits a byte
        wire = 7 * ((n + 15) // 16) + 22 * n
        return {"ms": ms, "ids": list(ids), "hz": self.state.st_hz if ms else 0,
                "max_hz": self.cfg.st_baud // (10 * wire) if n else 0}

    # True while the console runs a command's synchronous part: the log
    # lines that only repeat its answer are left out (commands/setup.py).
    console_busy = False
    bridge_lock = False  # the bridge holds the driver's lock (commands/bridge.py)

    # --- ST3215 bus servos: discovery and telemetry -------------------
    # self.st is the driver (st3215.driver.Driver), set by the app; None
    # when the bus could not be opened.
    st = None

    def st_driver(self):
        # The driver, when the bus is there and not bridged (the st verbs' first check).
        if self.st is None:
            raise CommandError("ST3215 bus is not available", 409)
        if self.state.bridge:
            raise CommandError("ST3215 bus is bridged to %s: the bus belongs to the PC until the bridge ends"
                               % ("USB" if self.state.bridge == "usb" else "a TCP client"), 409)
        return self.st

    async def st_scan(self, frm=None, to=None):
        # The discovered list becomes what this scan found.
        lo = ST_SCAN_FROM if frm is None else st_id(frm)
        hi = ST_SCAN_TO if to is None else st_id(to)
        if lo > hi:
            raise CommandError("Scan range must run from the lower id to the higher")
        drv = self.st_driver()
        found = await drv.scan(lo, hi)
        self.state.st_ids = found
        self.state.notify("st_ids")
        self.log("st: scan %d-%d found %s in %d ms" % (lo, hi, found or "none", drv.scan_ms))
        return list(found)

    async def st_service(self, sleep_ms, scanned=None):
        # Boot scan (then scanned()), then telemetry: a SYNC_READ of the
        # polled servos every st_telemetry_ms (0 = off; both settings read
        # live, a change applies at the next cycle). Each chunk of 16 servos
        # is one transaction and the bus lock is released between them, so a
        # command waits at most one; asked faster than the wire allows, a
        # cycle still leaves _TELEMETRY_GAP_MS to every other task (a
        # transaction holds the event loop while the bytes are on the wire).
        if self.st is None:
            return
        try:
            await self.st_scan()
        except CommandError as e:
            self.log("st: boot scan failed (%s)" % e)
        if scanned:
            scanned("st")
        st = self.state
        ticks = self.ticks
        cycles = 0
        t_rate = ticks()
        while True:
            period = self.settings.get("st_telemetry_ms")
            ids = self._polled()
            t0 = ticks()
            if period and ids and not st.bridge:  # paused while bridged
                try:
                    got = await self.st.sync_state(ids)
                    if got != st.st_telemetry:
                        st.st_telemetry = got
                        st.notify("st_telemetry")
                    got = None  # an unchanged read is not kept over the sleep
                    cycles += 1
                except CommandError as e:
                    self.log("st: telemetry (%s)" % e)
            dt = ticks_diff(t0, t_rate)
            if dt >= 1000 or not period:  # the achieved rate, over about a second
                st.st_hz = cycles * 1000 // dt if dt > 0 and period else 0
                cycles = 0
                t_rate = t0
            await sleep_ms(max(_TELEMETRY_GAP_MS, period - ticks_diff(ticks(), t0)) if period else 1000)

    def _polled(self):
        # The ids telemetry reads: those of st_telemetry_ids that were
        # discovered, or every discovered id; worked out again only when the
        # setting or the discovered list changes.
        want = self.settings.get("st_telemetry_ids")
        found = self.state.st_ids
        if found is not self._poll_found or want != self._poll_want:
            self._poll_found = found
            self._poll_want = want
            ids = found
            if want:
                ids = [i for i in (id_list(want) or ()) if i in found]
            self._poll_ids = ids
        return self._poll_ids

    _poll_found = _poll_want = None
    _poll_ids = ()

    # --- on demand: the forwarding stubs of the parts ----------------------
    # commands/st.py: the ST3215 verbs
    def st_ids(self):
        from .st import st_ids
        return st_ids(self)

    def st_list(self):
        from .st import st_list
        return st_list(self)

    def st_ping(self, sid):
        from .st import st_ping
        return st_ping(self, sid)

    def st_move(self, sid, pos, speed=None, acc=None):
        from .st import st_move
        return st_move(self, sid, pos, speed, acc)

    def st_move_all(self, targets, speed=None, acc=None):
        from .st import st_move_all
        return st_move_all(self, targets, speed, acc)

    def st_move_discovered(self, pos, speed=None, acc=None):
        from .st import st_move_discovered
        return st_move_discovered(self, pos, speed, acc)

    def st_torque(self, sid, on):
        from .st import st_torque
        return st_torque(self, sid, on)

    def st_state(self, sid):
        from .st import st_state
        return st_state(self, sid)

    def st_mode(self, sid, mode):
        from .st import st_mode
        return st_mode(self, sid, mode)

    def st_wheel(self, sid, speed, acc=None):
        from .st import st_wheel
        return st_wheel(self, sid, speed, acc)

    def st_calibrate(self, sid):
        from .st import st_calibrate
        return st_calibrate(self, sid)

    # commands/setup.py: settings, WiFi, radio mode, reboot, a servo's new
    # id, telemetry's settings (cold, as commands/bridge.py:
    # released after each call)
    def get_settings(self, name=None):
        return cold(_SETUP, "get_settings", self, name)

    def set_settings(self, texts):
        return cold(_SETUP, "set_settings", self, texts)

    def set_setting(self, name, text):
        return cold(_SETUP, "set_settings", self, {name: text})

    def set_wifi(self, ssid, password=""):
        # (tools/deploy.py checks credentials with Commands.set_wifi too)
        return cold(_SETUP, "set_wifi", self, ssid, password)

    def forget_wifi(self):
        return cold(_SETUP, "forget_wifi", self)

    def factory_reset(self, boot=None):
        return cold(_SETUP, "factory_reset", self, boot)

    def set_radio_mode(self, mode, reboot=True):
        return cold(_SETUP, "set_radio_mode", self, mode, reboot)

    def reboot(self, why="requested"):
        return cold(_SETUP, "reboot", self, why)

    def flash(self, message):
        return cold(_SETUP, "flash", self, message)

    def st_setid(self, sid, new):
        return cold(_SETUP, "st_setid", self, sid, new)

    def st_telemetry(self, hz=None, ids=None, ms=None):
        return cold(_SETUP, "st_telemetry", self, hz, ids, ms)

    # commands/bridge.py: the servo-bus bridge's checks and its start
    def bridge_check(self, kind, baud=None):
        return cold(_BRIDGE, "bridge_check", self, kind, baud)

    def bridge_begin(self, kind, baud=None):
        return cold(_BRIDGE, "bridge_begin", self, kind, baud)

    def bridge_end(self, why):
        # The bus back to the firmware: here, not in the part, since it must
        # not fail for want of heap to load one (the bus would stay bridged).
        st = self.state
        kind = st.bridge
        if not kind:
            return
        st.bridge = None
        if self.bridge_lock:
            self.bridge_lock = False
            self.st.lock.release()
        st.notify("bridge")
        self.log("bridge: %s bridge ended (%s); the firmware's servo tasks resume" % (kind, why))
