# BLE as the radio: the boot mode, or WiFi mode's fallback for this boot
# (no credentials, no IP in time, the station refused); the stored mode
# stays. Loaded on first use by the radio face's run.
from . import WIFI_TIMEOUT_MS, report


def start(app, mode, ssid, timed_out):
    log = app.log
    if mode != "wifi":
        report(app.state, "ble")
        log("radio: BLE mode, advertising")
    else:
        if not ssid:
            log("wifi: no credentials stored (use: wifi <ssid> <password>)")
        elif timed_out:
            log("wifi: no IP after %d s" % (WIFI_TIMEOUT_MS // 1000))
        report(app.state, "ble-fallback", "failed")
        log("radio: BLE advertising for this boot (boot mode stays wifi)")
    app.start_ble()
    app.booted("radio")
