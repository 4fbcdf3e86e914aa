# Radio modes. BLE is the default boot mode. In WiFi mode the station gets
# WIFI_TIMEOUT_MS to obtain an IP; otherwise BLE advertises for this boot
# and the stored mode stays WiFi.
from . import state as topics
from .compat import const, ticks_diff

WIFI_TIMEOUT_MS = const(10000)
_POLL_MS = const(100)


class Radio:
    def __init__(self, app):
        self.app = app
        self.board = app.board
        self.state = app.state
        self.settings = app.settings
        self.log = app.log
        self.wlan = None

    def _set(self, active, wifi_status=None, ip=None):
        st = self.state
        st.radio_active = active
        if wifi_status:
            st.wifi_status = wifi_status
        st.ip = ip
        st.notify(topics.RADIO)

    async def run(self):
        mode = self.settings.get("radio_mode")
        self.state.radio_mode = mode
        if mode == "wifi" and await self._connect():
            self.app.start_http()
            await self._watch()
            return
        self._set("ble" if mode == "ble" else "ble-fallback", None if mode == "ble" else "failed")
        if mode != "ble":
            self.log("wifi: no IP after %d s, BLE advertising for this boot" % (WIFI_TIMEOUT_MS // 1000))
        self.app.start_ble()

    async def _connect(self):
        ssid = self.settings.get("wifi_ssid")
        if not ssid:
            self.log("wifi: no credentials stored (use: wifi <ssid> <password>)")
            return False
        wlan = self.wlan = self.board.wlan()
        wlan.active(True)
        self.board.set_hostname(self.settings.get("hostname"))
        self._set(None, "connecting")
        self.log("wifi: connecting to '%s'" % ssid)
        wlan.connect(ssid, self.settings.get("wifi_password"))
        t0 = self.board.ticks_ms()
        while ticks_diff(self.board.ticks_ms(), t0) < WIFI_TIMEOUT_MS:
            if wlan.isconnected():
                self._up()
                return True
            await self.board.sleep_ms(_POLL_MS)
        wlan.disconnect()
        wlan.active(False)
        return False

    def _up(self):
        ip = self.wlan.ifconfig()[0]
        self._set("wifi", "connected", ip)
        self.log("WiFi connected, IP: " + ip)

    async def _watch(self):
        # A drop after boot is reported and the station reconnects by itself.
        while True:
            await self.board.sleep_ms(1000)
            up = self.wlan.isconnected()
            if not up and self.state.wifi_status == "connected":
                self._set("wifi", "reconnecting")
                self.log("wifi: connection lost, reconnecting")
                self.wlan.connect(self.settings.get("wifi_ssid"), self.settings.get("wifi_password"))
            elif up and self.state.wifi_status != "connected":
                self._up()
