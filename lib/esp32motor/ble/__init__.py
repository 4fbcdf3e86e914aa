# BLE front end: the GATT service, independent of the BLE stack. This face
# holds the UUIDs, the characteristic table, frames, advertising payloads and
# the hot write handler (Motors); the app imports it when BLE starts. Parts:
#   admin.py           the rarely written WiFi Config and ST Cmd, loaded with
#                      the first such write
#   aioble_binding.py  the board's binding (aioble), loaded by serve on the
#                      board; the simulator serves the same table through
#                      Bumble instead (tools/simulator/ble_bumble.py)
# A binding serves this table and calls Gatt.read / Gatt.write.
import asyncio
from binascii import hexlify

from ..compat import const
from ..errors import CommandError

NAME = "ESP32 Motor"
SERVICE_UUID = "E3910040-4567-4321-ABCD-ABCDEF012345"

MOTORS = "motors"
WIFI = "wifi"
BATTERY = "battery"
ST_LIST = "st_list"
ST_CMD = "st_cmd"
ST_STATE = "st_state"

# key, label, UUID, properties (R/W/N as the API reference), value length,
# receive buffer. Buffers exceed the longest valid write so that an
# over-long write arrives long and is rejected instead of truncated.
CHARACTERISTICS = (
    (MOTORS, "Motors", "E3910003-4567-4321-ABCD-ABCDEF012345", "RWN", 4, 20),
    (WIFI, "WiFi Config", "E3910004-4567-4321-ABCD-ABCDEF012345", "W", 97, 128),
    (BATTERY, "Battery", "E3910006-4567-4321-ABCD-ABCDEF012345", "R", 3, 0),
    (ST_LIST, "ST List", "E3910011-4567-4321-ABCD-ABCDEF012345", "RN", 16, 0),
    (ST_CMD, "ST Cmd", "E3910012-4567-4321-ABCD-ABCDEF012345", "W", 6, 20),
    (ST_STATE, "ST State", "E3910013-4567-4321-ABCD-ABCDEF012345", "R", 8, 0),
)

_ADV_FLAGS = const(0x01)
_ADV_NAME = const(0x09)             # complete local name
_ADV_UUID128 = const(0x07)          # complete list of 128-bit service UUIDs
_LE_GENERAL_NO_BREDR = const(0x06)  # LE General Discoverable | BR/EDR not supported


def _row(key):
    for c in CHARACTERISTICS:
        if c[0] == key:
            return c


def adv_payload():
    # Flags + complete local name (16 bytes); the UUID goes in the scan response.
    n = NAME.encode()
    return bytes((2, _ADV_FLAGS, _LE_GENERAL_NO_BREDR, len(n) + 1, _ADV_NAME)) + n


def scan_response():
    # The 128-bit service UUID as it goes over the air: least significant byte first.
    return bytes((17, _ADV_UUID128)) + int(SERVICE_UUID.replace("-", ""), 16).to_bytes(16, "little")


def frame(key, v):
    # A characteristic's value over the air, each byte & 0xFF, zero-padded to
    # the table's length: Motors [A, B, C, D] as i8 (motors the build lacks
    # read 0), ST List the ids, Battery (percent, mv) as [percent, mv >> 8,
    # mv & 0xFF], ST State state.st_state (id, error, position, load, voltage,
    # temperature) as [id, error, pos_lo, pos_hi, load_lo, load_hi, voltage,
    # temperature]; a write-only one (v empty) reads zeroed.
    if key == BATTERY:
        v = (v[0], v[1] >> 8, v[1])
    elif key == ST_STATE:
        sid, err, pos, load, volt, temp = v
        v = (sid, err, pos, pos >> 8, load, load >> 8, volt, temp)
    c = _row(key)
    out = bytearray(c[4] if c else 0)
    for i in range(min(len(out), len(v))):
        out[i] = v[i] & 0xFF
    return bytes(out)


class Gatt:
    # Reads build frames from the device state; writes go through the
    # command layer one at a time. `update(key, frame, notify)` is set by
    # the binding to push new values into its attribute table.
    def __init__(self, app):
        self.app = app
        self.commands = app.commands
        self.state = app.state
        self.log = app.log
        self.update = None
        self._lock = asyncio.Lock()
        self.state.subscribe(self._changed)

    def close(self):
        self.state.unsubscribe(self._changed)
        self.update = None

    def read(self, key):
        st = self.state
        v = ()  # write-only: zeroed
        if key == MOTORS:
            v = st.motors
        elif key == BATTERY:  # the same reading as HTTP /battery
            b = self.commands.battery()
            v = (b["percentage"], b["voltage_mv"])
        elif key == ST_LIST:
            v = st.st_ids
        elif key == ST_STATE:
            v = st.st_state
        return frame(key, v)

    def _changed(self, topic):
        # Every readable characteristic follows its state topic; the ones
        # with N in the table are notified.
        key = ST_LIST if topic == "st_ids" else topic
        c = _row(key)
        if c and self.update is not None and "R" in c[3]:
            self.update(key, self.read(key), "N" in c[3])

    async def write(self, key, data, handle=0):
        # Returns True if applied. A rejected write changes nothing and
        # logs one line; the GATT write itself always succeeds.
        data = bytes(data)
        c = _row(key)
        label = c[1] if c else key
        if key == WIFI or key == ST_CMD:
            from . import admin  # loaded on first use: rarely written

            shown = admin.log_bytes(key, data)
        else:
            shown = hexlify(data, " ").decode()
        self.log("ble: write %s handle 0x%04x len %d: %s" % (label, handle, len(data), shown))
        async with self._lock:  # e.g. a rescan finishes before the next write
            try:
                if key == MOTORS:
                    # the first MOTOR_COUNT bytes as i8; the command layer checks the range
                    n = len(self.state.motors)
                    if len(data) < n:
                        raise CommandError("Motors write needs at least %d bytes, got %d" % (n, len(data)))
                    p = []
                    for b in data[:n]:
                        p.append(b - 256 if b > 127 else b)
                    self.commands.set_motors(p, True, "ble")
                elif key == WIFI or key == ST_CMD:
                    await admin.apply(self, key, data)
                else:
                    raise CommandError("%s is read-only" % label)
                return True
            except CommandError as e:
                s = e.status
                s = "rejected" if s == 400 else "refused" if s == 409 else "failed"
                self.log("ble: %s write %s: %s" % (label, s, e.message))
            except Exception as e:  # a fault in one write must not end the service
                self.log("ble: %s write failed: %r" % (label, e))
            return False

    def serving(self):
        # The binding is about to advertise: the app is serving (ota/status.py's probation).
        self.app.serving()

    def connected(self, who=""):
        self.log("ble: connected %s" % who)

    def disconnected(self, who=""):
        self.log("ble: disconnected %s" % who)
        if self.app.settings.get("ble_disconnect_stop"):
            self.commands.stop_motors("ble disconnect")
        elif self.commands.holder == "ble":
            self.commands.stop_lease()  # the motors keep running, as set; no timeout request


async def serve(app):
    # App.start_ble runs this: the board's binding serves the table. The
    # board is handed the aioble binding's constructor (the hardware layer
    # imports no front end); the simulated board brings its own.
    binding = app.board.ble(board_binding)
    gatt = Gatt(app)
    try:
        await binding.run(gatt)
    finally:
        gatt.close()


def board_binding(uuid_type):
    # The aioble binding (aioble_binding.py) over the board's bluetooth.UUID.
    from .aioble_binding import Binding  # loaded on first use: imports aioble

    return Binding(uuid_type)
