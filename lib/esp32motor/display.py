# SSD1306 status screen: radio mode, IP or "BLE", battery, motor powers,
# and short flash messages ("WiFi Saved!") that later issues trigger.
from . import battery
from .compat import const, ticks_diff

_FLASH_MS = const(2000)
_REFRESH_MS = const(250)


def status_lines(state, has_battery):
    # Pure: the text of the status screen, one string per 8-pixel row.
    if state.radio_active == "wifi":
        radio = "WiFi " + (state.ip or "lost")  # no IP while reconnecting after a drop
    elif state.radio_active in ("ble", "ble-fallback"):
        radio = "BLE" + (" (no WiFi)" if state.radio_active == "ble-fallback" else "")
    else:
        radio = "WiFi connecting" if state.wifi_status == "connecting" else "starting"
    lines = ["ESP32 Motor", radio[:16]]
    if has_battery and state.low_battery:
        lines.append("LOW BAT %sV" % battery.format_volts(state.battery_mv))
    elif has_battery:
        lines.append("Bat %sV %d%%" % (battery.format_volts(state.battery_mv), state.battery_pct))
    else:
        lines.append("Bat n/a")
    row = ""
    for i, m in enumerate(state.motor_ids):
        row += "%s%4d " % (m.upper(), state.motors[i])
        if i % 2 == 1:
            lines.append(row.rstrip())
            row = ""
    if row:
        lines.append(row.rstrip())
    if state.servo_angle is not None:
        lines.append("Servo %d" % state.servo_angle)
    if state.last_stop and not any(state.motors):
        lines.append(("Stop: " + state.last_stop)[:16])
    return lines


class Display:
    def __init__(self, app):
        self.fb = app.display
        self.app = app
        self._dirty = True
        self._flash_at = None
        app.state.subscribe(self._changed)

    def _changed(self, topic):
        self._dirty = True
        if topic == "flash":
            self._flash_at = self.app.board.ticks_ms()

    def draw(self):
        fb = self.fb
        st = self.app.state
        fb.fill(0)
        if self._flash_at is not None and st.flash_message:
            fb.text(st.flash_message[:16], 0, 28, 1)
        else:
            for i, line in enumerate(status_lines(st, self.app.cfg.has_battery)[:8]):
                fb.text(line, 0, i * 8, 1)
        fb.show()

    async def run(self):
        board = self.app.board
        while True:
            if self._flash_at is not None and ticks_diff(board.ticks_ms(), self._flash_at) > _FLASH_MS:
                self._flash_at = None
                self._dirty = True
            if self._dirty:
                self._dirty = False
                try:
                    self.draw()
                except OSError as e:  # a loose display must not stop the app
                    self.app.log("display: %s" % e)
                    return
            await board.sleep_ms(_REFRESH_MS)
