# The command layer: every front end (HTTP, WebSocket, BLE, console) calls
# these, and validation lives only here. A rejected command changes nothing.
from . import battery, state as topics
from . import settings as settings_mod
from .compat import const, ticks_ms
from .errors import CommandError
from .parse import parse_int

ANGLE_ERROR = "Angle must be between 0 and 180"
POWER_ERROR = "Power must be between -100 and 100"
ST_ID_ERROR = "ST3215 id must be between 1 and 253"
ST_POSITION_ERROR = "Position must be between 0 and 4095"
ST_SPEED_ERROR = "Speed must be between 0 and 4095"
ST_ACC_ERROR = "Acceleration must be between 0 and 254"
ST_SPEED_DEFAULT = 1000  # steps/s when a move gives none
ST_ACC_DEFAULT = 50      # x100 steps/s^2, as the seed's app examples
_ST_SCAN_FROM = const(1)
_ST_SCAN_TO = const(20)
# Settings read only at boot; the rest (motor_timeout_ms, low_battery_mv,
# ble_disconnect_stop, api_token, ...) apply at once.
AT_BOOT = ("wifi_ssid", "wifi_password", "radio_mode", "motor_mode", "hostname", "watchdog_s")
# Settings with a command of their own, whose rules (an SSID of 1-32 bytes, a
# reboot into the new radio mode) must not be bypassed by `set`.
OWN_COMMAND = {
    "wifi_ssid": "wifi <ssid> <password>",
    "wifi_password": "wifi <ssid> <password>",
    "radio_mode": "wi / ble",
    "motor_mode": "the deploy tool (tools/deploy.py --motors)",
}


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
            if name in OWN_COMMAND:
                raise CommandError("%s is set with: %s" % (name, OWN_COMMAND[name]))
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
        # Every interface's reading; zeroes in four_motor builds, as the seed says.
        mv, pct = (self.state.battery_mv, self.state.battery_pct) if self.cfg.has_battery else (0, 0)
        return {"voltage": battery.format_volts(mv), "voltage_mv": mv, "percentage": pct}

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
            "st": {"ids": list(st.st_ids), "bus": st.st_impl, "telemetry": tele, "errors": dict(st.st_errors)},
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

    # --- ST3215 bus servos --------------------------------------------
    # self.st is the driver (st3215.driver.Driver), set by the app; None
    # when the bus could not be opened.
    st = None

    def _st(self):
        if self.st is None:
            raise CommandError("ST3215 bus is not available", 409)
        return self.st

    def st_ids(self):
        return list(self.state.st_ids)

    async def st_scan(self, frm=None, to=None):
        # The discovered list becomes what this scan found.
        lo = _ST_SCAN_FROM if frm is None else number(frm, "u8", 1, 253, ST_ID_ERROR)
        hi = _ST_SCAN_TO if to is None else number(to, "u8", 1, 253, ST_ID_ERROR)
        if lo > hi:
            raise CommandError("Scan range must run from the lower id to the higher")
        drv = self._st()
        found = await drv.scan(lo, hi)
        self.state.st_ids = found
        self.state.notify(topics.ST_IDS)
        self.log("st: scan %d-%d found %s in %d ms" % (lo, hi, found or "none", drv.scan_ms))
        return list(found)

    async def st_list(self):
        return await self.st_scan()

    async def st_ping(self, sid):
        sid = st_id(sid)
        err = await self._st().ping(sid)
        self._st_error(sid, err)
        return {"id": sid, "ok": True, "error": err}

    async def st_move(self, sid, pos, speed=None, acc=None):
        sid = st_id(sid)
        pos = number(pos, "u16", 0, 4095, ST_POSITION_ERROR)
        speed, acc = _st_speed_acc(speed, acc)
        self._st_not_wheel([sid])
        self._st_error(sid, await self._st().move(sid, pos, speed, acc))
        return {"id": sid, "position": pos, "speed": speed, "acc": acc}

    async def st_move_all(self, targets, speed=None, acc=None):
        # targets {id: position}: every id discovered, one SYNC_WRITE.
        speed, acc = _st_speed_acc(speed, acc)
        moves = []
        seen = []
        for sid, pos in targets.items():
            sid = st_id(sid)
            if sid in seen:
                raise CommandError("ST3215 id %d given twice" % sid)
            seen.append(sid)
            moves.append((sid, number(pos, "u16", 0, 4095, ST_POSITION_ERROR), speed, acc))
        if not moves:
            raise CommandError("Give at least one <id>=<position>")
        for sid in seen:
            if sid not in self.state.st_ids:
                raise CommandError("ST3215 id %d is not discovered (scan first)" % sid, 409)
        moves.sort()
        self._st_not_wheel(seen)
        await self._st().move_many(moves)
        return {"moved": [m[0] for m in moves], "positions": [m[1] for m in moves], "speed": speed, "acc": acc}

    async def st_move_discovered(self, pos, speed=None, acc=None):
        pos = number(pos, "u16", 0, 4095, ST_POSITION_ERROR)
        speed, acc = _st_speed_acc(speed, acc)
        ids = self._st_discovered()
        self._st_not_wheel(ids)
        await self._st().move_many([(sid, pos, speed, acc) for sid in ids])
        return {"moved": ids, "position": pos, "speed": speed, "acc": acc}

    async def st_torque(self, sid, on):
        # sid None: every discovered servo at once (one SYNC_WRITE).
        on = _st_flag(on, "Torque must be 0 or 1")
        if sid is None:
            ids = self._st_discovered()
            await self._st().torque_many(ids, on)
            return {"ids": ids, "torque": on}
        sid = st_id(sid)
        self._st_error(sid, await self._st().torque(sid, on))
        return {"id": sid, "torque": on}

    async def st_setid(self, sid, new):
        sid = st_id(sid)
        new = number(new, "u8", 1, 253, "New ST3215 id must be between 1 and 253")
        if new == sid:
            raise CommandError("New ST3215 id must differ from the current one")
        await self._st().set_id(sid, new)
        self.log("st: id %d is now %d" % (sid, new))
        found = await self.st_scan()
        if new not in found:  # outside the default range, but it answered
            found = sorted(found + [new])
            self.state.st_ids = found
            self.state.notify(topics.ST_IDS)
        return found

    async def st_state(self, sid):
        sid = st_id(sid)
        try:
            d = await self._st().state(sid)
        except CommandError:
            self.state.st_state = (sid, 0xFF, 0, 0, 0, 0)
            self.state.notify(topics.ST_STATE)
            raise
        self.state.st_state = (sid, 0, d.pop("position_raw"), d.pop("load_raw"), d["voltage"], d["temperature"])
        self.state.notify(topics.ST_STATE)
        self._st_error(sid, d["error"])
        d["id"] = sid
        return d

    async def st_mode(self, sid, mode):
        sid = st_id(sid)
        if mode in ("servo", "position"):
            mode = 0
        elif mode in ("wheel", "speed"):
            mode = 1
        m = _st_flag(mode, "Mode must be servo (0) or wheel (1)")
        await self._st().set_mode(sid, 1 if m else 0)
        return {"id": sid, "mode": "wheel" if m else "servo"}

    async def st_wheel(self, sid, speed, acc=None):
        # Wheel mode only: turn at a signed speed (0 stops), WritePosEx layout.
        sid = st_id(sid)
        speed = number(speed, "i16", -4095, 4095, "Wheel speed must be between -4095 and 4095")
        acc = ST_ACC_DEFAULT if acc is None else number(acc, "u8", 0, 254, ST_ACC_ERROR)
        drv = self._st()
        if await drv.mode(sid) != 1:
            raise CommandError("ST3215 id %d is in servo mode: set wheel mode first" % sid, 409)
        self._st_error(sid, await drv.move(sid, 0, speed, acc))
        return {"id": sid, "speed": speed, "acc": acc}

    async def st_calibrate(self, sid):
        # The present position becomes the middle (2048).
        sid = st_id(sid)
        self._st_error(sid, await self._st().calibrate(sid))
        return {"id": sid, "position": 2048}

    async def st_poll(self):
        # One telemetry round: a SYNC_READ of every discovered servo.
        ids = self.st_ids()
        if self.st is None or not ids:
            return
        got = await self.st.sync_state(ids)
        if got != self.state.st_telemetry:
            self.state.st_telemetry = got
            self.state.notify(topics.ST_TELEMETRY)

    async def st_service(self, sleep_ms):
        # Boot scan, then telemetry every st_telemetry_ms (0 = off, read live).
        if self.st is None:
            return
        try:
            await self.st_scan()
        except CommandError as e:
            self.log("st: boot scan failed (%s)" % e)
        while True:
            period = self.settings.get("st_telemetry_ms")
            if period:
                try:
                    await self.st_poll()
                except CommandError as e:
                    self.log("st: telemetry (%s)" % e)
            await sleep_ms(period or 1000)

    def _st_not_wheel(self, ids):
        # A position written in wheel mode would make the servo turn on and on.
        modes = self._st().modes
        for sid in ids:
            if modes.get(sid) == 1:
                raise CommandError("ST3215 id %d is in wheel mode: use st_wheel or set servo mode" % sid, 409)

    def _st_discovered(self):
        if not self.state.st_ids:
            raise CommandError("No ST3215 servos discovered (scan first)", 409)
        return list(self.state.st_ids)

    def _st_error(self, sid, err):
        if err:
            self.log("st: id %d reports error 0x%02X" % (sid, err))


def st_id(value):
    return number(value, "u8", 1, 253, ST_ID_ERROR)


def _st_speed_acc(speed, acc):
    speed = ST_SPEED_DEFAULT if speed is None else number(speed, "u16", 0, 4095, ST_SPEED_ERROR)
    acc = ST_ACC_DEFAULT if acc is None else number(acc, "u8", 0, 254, ST_ACC_ERROR)
    return speed, acc


def _st_flag(value, message):
    if value is True or value is False:
        return value
    return number(value, "u8", 0, 1, message) == 1


def _text(value, what):
    if isinstance(value, (bytes, bytearray)):
        try:
            return bytes(value).decode()
        except UnicodeError:
            raise CommandError(what + " must be valid UTF-8")
    if not isinstance(value, str):
        raise CommandError(what + " must be text")
    return value
