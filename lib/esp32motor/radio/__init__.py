# Radio modes. BLE is the default boot mode. In WiFi mode the station gets
# WIFI_TIMEOUT_MS to obtain an IP; otherwise (or with no credentials) BLE
# advertises for this boot and the stored mode stays WiFi. A drop after
# boot is reported and the station reconnects without a reboot. This face
# (core) is the app's radio task, imported at boot. Part:
#   ble_fallback.py  BLE as the radio (the mode, or WiFi's fallback for this
#                    boot), loaded on first use
from ..compat import const, ticks_diff

WIFI_TIMEOUT_MS = const(10000)
RETRY_MS = const(10000)  # while dropped: ask the station again this often
_POLL_MS = const(100)
_WATCH_MS = const(1000)


def report(st, active, wifi_status=None, ip=None):
    # The radio's part of the state, and its topic.
    st.radio_active = active
    if wifi_status:
        st.wifi_status = wifi_status
    st.ip = ip
    st.notify("radio")


def _join(app, wlan):
    get = app.settings.get
    try:
        wlan.connect(get("wifi_ssid"), get("wifi_password"))
        return True
    except OSError as e:
        app.log("wifi: connect failed (%s)" % e)
        return False


async def run(app):
    # The app's radio task.
    board, st, log, get = app.board, app.state, app.log, app.settings.get
    st.radio_mode = mode = get("radio_mode")
    ssid = get("wifi_ssid")
    up = timed_out = False
    if mode == "wifi" and ssid:
        wlan = board.wlan()
        board.set_hostname(get("hostname"))  # before the interface is up
        wlan.active(True)
        report(st, None, "connecting")
        log("wifi: connecting to '%s'" % ssid)
        t0 = board.ticks_ms()
        up = _join(app, wlan)
        while up:
            if ticks_diff(board.ticks_ms(), t0) >= WIFI_TIMEOUT_MS:
                up = False
                timed_out = True
            elif wlan.isconnected():
                break
            else:
                await board.sleep_ms(_POLL_MS)
        if not up:
            wlan.disconnect()
            wlan.active(False)
    if not up:
        # loaded on first use: BLE mode, or WiFi's fallback to BLE for this boot
        from .ble_fallback import start

        start(app, mode, ssid, timed_out)
        return
    # Connected: HTTP starts. After that a drop is reported and the
    # station asked again every RETRY_MS; no reboot, no second server.
    start = app.start_http
    asked = None
    while True:
        if up:
            if st.wifi_status != "connected":
                ip = wlan.ifconfig()[0]
                report(st, "wifi", "connected", ip)
                log("WiFi connected, IP: " + ip)  # users read the address here
                if start:
                    start()
                    start = None
                    app.start_mqtt()
            asked = None
        else:
            if st.wifi_status == "connected":
                report(st, "wifi", "reconnecting")
                log("wifi: connection lost, reconnecting")
            if asked is None or ticks_diff(board.ticks_ms(), asked) >= RETRY_MS:
                asked = board.ticks_ms()
                _join(app, wlan)
        await board.sleep_ms(_WATCH_MS)
        up = wlan.isconnected()
