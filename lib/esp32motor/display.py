# SSD1306 status screen: radio mode, IP or "BLE", battery, motor powers,
# and short flash messages ("WiFi Saved!") that later issues trigger.
from . import VERSION
from .battery import format_volts
from .compat import const, ticks_diff

_FLASH_MS = const(2000)
_REFRESH_MS = const(250)


def status_lines(state, has_battery):
    # Pure: the text of the status screen, one string per 8-pixel row.
    a = state.radio_active
    if a == "wifi":
        radio = "WiFi " + (state.ip or "lost")  # no IP while reconnecting after a drop
    elif a == "ble":
        radio = "BLE"
    elif a == "ble-fallback":
        radio = "BLE (no WiFi)"
    else:
        radio = "WiFi connecting" if state.wifi_status == "connecting" else "starting"
    lines = ["ESP32 Motor", radio[:16], ("v%s%s" % (VERSION, " probation" if state.probation else ""))[:16]]
    mv = format_volts(state.battery_mv)
    if not has_battery:
        lines.append("Bat n/a")
    elif state.low_battery:
        lines.append("LOW BAT %sV" % mv)
    else:
        lines.append("Bat %sV %d%%" % (mv, state.battery_pct))
    row = ""
    for i, m in enumerate(state.motor_ids):
        row += "%s%4d " % (m.upper(), state.motors[i])
        if i % 2 or i == len(state.motor_ids) - 1:
            lines.append(row.rstrip())
            row = ""
    if state.servo_angle is not None:
        lines.append("Servo %d" % state.servo_angle)
    if state.last_stop and not any(state.motors):
        lines.append(("Stop: " + state.last_stop)[:16])
    return lines


async def run(app):
    # The display task: the status screen, redrawn when the state changes,
    # or a flash message for 2 s.
    board, fb, st = app.board, app.display, app.state
    dirty = True
    flash_at = None

    def changed(topic):
        nonlocal dirty, flash_at
        if topic == "st_telemetry":  # not on the screen: no redraw (and I2C frame) per servo read
            return
        dirty = True
        if topic == "flash":
            flash_at = board.ticks_ms()

    st.subscribe(changed)
    while True:
        if flash_at is not None and ticks_diff(board.ticks_ms(), flash_at) > _FLASH_MS:
            flash_at = None
            dirty = True
        if dirty:
            dirty = False
            try:
                fb.fill(0)
                if flash_at is not None and st.flash_message:
                    fb.text(st.flash_message[:16], 0, 28, 1)
                else:
                    for i, line in enumerate(status_lines(st, app.cfg.has_battery)[:8]):
                        fb.text(line, 0, i * 8, 1)
                fb.show()
            except OSError as e:  # a loose display must not stop the app
                app.log("display: %s" % e)
                return
        await board.sleep_ms(_REFRESH_MS)
