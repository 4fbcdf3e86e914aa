# Radio modes. BLE is the default boot mode. In WiFi mode the station gets
# WIFI_TIMEOUT_MS to obtain an IP; otherwise (or with no credentials) BLE
# advertises for this boot and the stored mode stays WiFi. A drop after
# boot is reported and the station reconnects without a reboot.
from . import state as topics
from .compat import const, ticks_diff

WIFI_TIMEOUT_MS = const(10000)
RETRY_MS = const(10000)  # while dropped: ask the station again this often
_POLL_MS = const(100)
_WATCH_MS = const(1000)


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
        if mode == "wifi":
            if await self._connect():
                self.app.start_http()
                await self._watch()
                return
            self._set("ble-fallback", "failed")
            self.log("radio: BLE advertising for this boot (boot mode stays wifi)")
        else:
            self._set("ble")
            self.log("radio: BLE mode, advertising")
        self.app.start_ble()

    async def _connect(self):
        ssid = self.settings.get("wifi_ssid")
        if not ssid:
            self.log("wifi: no credentials stored (use: wifi <ssid> <password>)")
            return False
        wlan = self.wlan = self.board.wlan()
        self.board.set_hostname(self.settings.get("hostname"))  # before the interface is up
        wlan.active(True)
        self._set(None, "connecting")
        self.log("wifi: connecting to '%s'" % ssid)
        t0 = self.board.ticks_ms()
        if self._join():
            while ticks_diff(self.board.ticks_ms(), t0) < WIFI_TIMEOUT_MS:
                if wlan.isconnected():
                    self._up()
                    return True
                await self.board.sleep_ms(_POLL_MS)
            self.log("wifi: no IP after %d s" % (WIFI_TIMEOUT_MS // 1000))
        wlan.disconnect()
        wlan.active(False)
        return False

    def _join(self):
        try:
            self.wlan.connect(self.settings.get("wifi_ssid"), self.settings.get("wifi_password"))
            return True
        except OSError as e:
            self.log("wifi: connect failed (%s)" % e)
            return False

    def _up(self):
        ip = self.wlan.ifconfig()[0]
        self._set("wifi", "connected", ip)
        self.log("WiFi connected, IP: " + ip)  # users read the address here

    async def _watch(self):
        board = self.board
        asked = None
        while True:
            await board.sleep_ms(_WATCH_MS)
            up = self.wlan.isconnected()
            if up:
                if self.state.wifi_status != "connected":
                    self._up()
                asked = None
                continue
            if self.state.wifi_status == "connected":
                self._set("wifi", "reconnecting")
                self.log("wifi: connection lost, reconnecting")
            if asked is None or ticks_diff(board.ticks_ms(), asked) >= RETRY_MS:
                asked = board.ticks_ms()
                self._join()
