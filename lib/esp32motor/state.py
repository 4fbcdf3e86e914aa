# The one device state. Only the command layer writes it; front ends that
# push (BLE notify, WebSocket, OLED) subscribe to the topics they show.

# Topics (notify's argument), as plain strings: "motors", "servo",
# "battery", "st_ids", "st_state", "st_telemetry", "radio", "stop", "flash",
# "settings", "ota", "bridge".

class DeviceState:
    def __init__(self, motor_ids):
        self.motor_ids = motor_ids
        self.motors = [0] * len(motor_ids)
        self.servo_angle = None        # None until set: the output is released
        self.battery_mv = 0
        self.battery_pct = 0
        self.st_ids = []               # discovered ST3215 ids, ascending
        # last ST3215 state read: (id, error, position, load, voltage, temperature),
        # raw register values; error 0xFF when the servo did not answer
        self.st_state = (0, 0, 0, 0, 0, 0)
        self.st_telemetry = {}         # id -> dict of last sync-read values
        self.st_hz = 0                 # telemetry cycles per second, as achieved
        self.st_impl = None            # "c" or "python": which bus is active
        self.st_codec = None           # "c" or "python": which packet codec
        self.st_errors = {}            # ST3215 bus counters: timeouts, bad_replies, retries
        self.bridge = None             # "usb" or "tcp" while the servo bus is bridged
        self.radio_mode = "ble"        # persisted boot mode
        self.radio_active = None       # "wifi", "ble" or "ble-fallback"
        self.wifi_status = "off"       # off, connecting, connected, failed
        self.ip = None
        self.last_stop = None          # reason of the last forced stop
        self.low_battery = False       # cutoff active: non-zero motor commands refused
        self.flash_message = None
        self.probation = False         # an update boots on trial (ota/)
        self._observers = []
        self.log = print  # the app puts its log here (the console redraws around it)

    def subscribe(self, fn):
        self._observers.append(fn)

    def unsubscribe(self, fn):
        if fn in self._observers:
            self._observers.remove(fn)

    def notify(self, topic):
        for fn in tuple(self._observers):
            try:
                fn(topic)
            except Exception as e:  # one bad observer must not stop the rest
                self.log("observer error: " + repr(e))

    def motor_dict(self):
        d = {}
        for i, m in enumerate(self.motor_ids):
            d[m] = self.motors[i]
        return d
