# The command layer: every front end (HTTP, WebSocket, BLE, console) calls
# these, and validation lives only here. A rejected command changes nothing.
from . import battery, state as topics
from . import settings as settings_mod
from .compat import ticks_ms
from .errors import CommandError
from .parse import parse_int

ANGLE_ERROR = "Angle must be between 0 and 180"
POWER_ERROR = "Power must be between -100 and 100"
# Settings read only at boot; the rest (motor_timeout_ms, low_battery_mv,
# ble_disconnect_stop, api_token, ...) apply at once.
AT_BOOT = ("wifi_ssid", "wifi_password", "radio_mode", "motor_mode", "hostname", "watchdog_s")


def number(value, kind, lo, hi, message):
    # Text from HTTP/console goes through the Rust-exact parser; ints from
    # BLE frames are range-checked the same way.
    if isinstance(value, str):
        value = parse_int(value, kind)
    elif isinstance(value, bool) or not isinstance(value, int):
        value = None
    if value is None or value < lo or value > hi:
        raise CommandError(message)
    return value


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
        self.last_control_ms = self.ticks()  # last motor command or heartbeat
        self.lease_ms = 0        # timeout a client asked for (heartbeat), not stored

    # --- motors -------------------------------------------------------
    def motor_index(self, mid):
        if isinstance(mid, str) and len(mid) == 1 and mid in self.state.motor_ids:
            return self.state.motor_ids.index(mid)
        if isinstance(mid, str) and len(mid) == 1 and mid in "abcd":
            raise CommandError(
                "Motor '%s' is not available in the %s build (motors: %s)"
                % (mid, self.cfg.motor_mode, ", ".join(self.state.motor_ids))
            )
        raise CommandError("Invalid motor id (motors: %s)" % ", ".join(self.state.motor_ids))

    def set_motors(self, values):
        # values: {motor_id: power}; only these change, all at once.
        new = list(self.state.motors)
        for mid, power in values.items():
            new[self.motor_index(mid)] = number(power, "i8", -100, 100, POWER_ERROR)
        self._apply_motors(new)
        return new

    def set_motor_list(self, powers):
        # Positional powers A, B, ... (BLE frames, console `m`).
        if len(powers) != len(self.state.motors):
            raise CommandError("Need %d motor powers" % len(self.state.motors))
        new = [number(p, "i8", -100, 100, POWER_ERROR) for p in powers]
        self._apply_motors(new)
        return new

    def set_motor(self, mid, power):
        i = self.motor_index(mid)
        p = number(power, "i8", -100, 100, POWER_ERROR)
        new = list(self.state.motors)
        new[i] = p
        self._apply_motors(new)
        return p

    def set_all_motors(self, power):
        p = number(power, "i8", -100, 100, POWER_ERROR)
        self._apply_motors([p] * len(self.state.motors))
        return p

    def stop_motors(self, reason):
        # Forced stop (loss of control, shutdown): never refused.
        self.state.last_stop = reason
        was_moving = any(self.state.motors)
        self._apply_motors([0] * len(self.state.motors), check=False)
        if was_moving:
            self.log("motors stopped: " + reason)
        self.state.notify(topics.STOP)

    def _apply_motors(self, new, check=True):
        if check and self.guard:
            self.guard(new)
        self.motors.apply(new)
        if check:
            self.last_control_ms = self.ticks()
        changed = new != self.state.motors
        self.state.motors = new
        if changed:
            self.state.notify(topics.MOTORS)

    def heartbeat(self, timeout_ms=None):
        # A client says it is still in control; it may ask for a motor
        # timeout for its session (0 ends the request). Not stored in flash.
        if timeout_ms is not None:
            self.lease_ms = number(timeout_ms, "u32", 0, 600000, "timeout_ms must be between 0 and 600000")
        self.last_control_ms = self.ticks()
        return {"ok": True, "timeout_ms": self.motor_timeout_ms()}

    def motor_timeout_ms(self):
        # The shorter of the stored setting and a client's request; 0 = off.
        a = self.settings.get("motor_timeout_ms")
        b = self.lease_ms
        if a and b:
            return min(a, b)
        return a or b

    # --- settings -----------------------------------------------------
    def get_settings(self, name=None):
        # Every setting (or one), secrets masked.
        pub = self.settings.public()
        if name is None:
            return pub
        if name not in pub:
            raise CommandError("Unknown setting '%s'" % name)
        return {name: pub[name]}

    def set_settings(self, texts):
        # {name: text} from the console or HTTP: all valid, then one write.
        values = {}
        for name, text in texts.items():
            values[name] = settings_mod.from_text(name, text)
        if not values:
            raise CommandError("No setting given")
        self.settings.update(values)
        for name in values:
            shown = "(hidden)" if name in settings_mod.SECRETS else repr(values[name])
            self.log("settings: %s = %s" % (name, shown))
        self.state.notify(topics.SETTINGS)
        return self.get_settings()

    def set_setting(self, name, text):
        return self.set_settings({name: text})

    # --- PWM servo ----------------------------------------------------
    def set_servo(self, angle):
        a = number(angle, "u8", 0, 180, ANGLE_ERROR)
        self.servo.set_angle(a)
        self.state.servo_angle = a
        self.state.notify(topics.SERVO)
        return a

    def release_servo(self):
        self.servo.release()
        self.state.servo_angle = None
        self.state.notify(topics.SERVO)

    # --- battery ------------------------------------------------------
    def battery(self):
        mv = self.state.battery_mv
        return {"voltage": battery.format_volts(mv), "voltage_mv": mv, "percentage": self.state.battery_pct}

    def config(self):
        return {
            "motor_mode": self.cfg.motor_mode,
            "motor_count": self.cfg.motor_count,
            "motors": list(self.state.motor_ids),
        }

    def snapshot(self):
        # Everything at once: GET /state, WebSocket pushes, console, BLE.
        from .compat import mem_free, ticks_diff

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
            "st": {"ids": list(st.st_ids), "bus": st.st_impl, "telemetry": tele},
            "last_stop": st.last_stop,
            "low_battery": getattr(st, "low_battery", False),
            "uptime_ms": ticks_diff(ticks_ms(), self.boot_ms),
            "free_heap": mem_free(),
        }

    # --- radio and WiFi -----------------------------------------------
    def set_wifi(self, ssid, password=""):
        # ssid/password as str (console) or bytes (BLE); limits in bytes.
        ssid = _text(ssid, "SSID")
        password = _text(password, "Password")
        n = len(ssid.encode())
        if n < 1 or n > 32:
            raise CommandError("SSID must be 1-32 bytes")
        if len(password.encode()) > 64:
            raise CommandError("Password must be at most 64 bytes")
        self.settings.update({"wifi_ssid": ssid, "wifi_password": password})
        self.log("wifi: credentials saved for '%s'" % ssid)
        self.flash("WiFi Saved!")
        return ssid

    def set_radio_mode(self, mode, reboot=True):
        if mode not in ("ble", "wifi"):
            raise CommandError("Radio mode must be ble or wifi")
        self.settings.update({"radio_mode": mode})
        self.state.radio_mode = mode
        self.state.notify(topics.RADIO)
        if reboot:
            self.reboot("radio mode " + mode)
        return mode

    def reboot(self, why="requested"):
        self.log("rebooting: " + why)
        if self.reboot_hook:
            self.reboot_hook(why)

    def flash(self, message):
        self.state.flash_message = message
        self.state.notify(topics.FLASH)


def _text(value, what):
    if isinstance(value, (bytes, bytearray)):
        try:
            return bytes(value).decode()
        except UnicodeError:
            raise CommandError(what + " must be valid UTF-8")
    if not isinstance(value, str):
        raise CommandError(what + " must be text")
    return value
