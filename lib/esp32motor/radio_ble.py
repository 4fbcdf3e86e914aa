# BLE as the radio: the boot mode, or WiFi mode's fallback for this boot
# (no credentials, no IP in time, the station refused); the stored mode
# stays. Loaded on first use by Radio.run.
from .radio import WIFI_TIMEOUT_MS


def start(radio, mode, ssid, timed_out):
    log = radio.app.log
    if mode != "wifi":
        radio._set("ble")
        log("radio: BLE mode, advertising")
    else:
        if not ssid:
            log("wifi: no credentials stored (use: wifi <ssid> <password>)")
        elif timed_out:
            log("wifi: no IP after %d s" % (WIFI_TIMEOUT_MS // 1000))
        radio._set("ble-fallback", "failed")
        log("radio: BLE advertising for this boot (boot mode stays wifi)")
    radio.app.start_ble()
