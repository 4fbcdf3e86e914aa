# The BLE GATT service, independent of the BLE stack: UUIDs, the
# characteristic table, frame codecs, advertising payloads and the write
# handlers. A binding (ble_aioble on the board, tools/ble_bumble on the
# host) serves this table and calls Gatt.read / Gatt.write.
import asyncio

from . import state as topics
from .compat import const
from .errors import CommandError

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

_WIFI_MAX = const(97)  # 32 SSID + separator + 64 password
_ST_LIST_LEN = const(16)
_ST_CMD_LEN = const(6)
_SCAN_FROM = const(1)  # opcode 0x06 defaults for a 0 byte
_SCAN_TO = const(20)

_ADV_FLAGS = const(0x01)
_ADV_NAME = const(0x09)             # complete local name
_ADV_UUID128 = const(0x07)          # complete list of 128-bit service UUIDs
_LE_GENERAL_NO_BREDR = const(0x06)  # LE General Discoverable | BR/EDR not supported
_ADV_MAX = const(31)
_OUTCOME = {400: "rejected", 409: "refused"}


def label(key):
    for c in CHARACTERISTICS:
        if c[0] == key:
            return c[1]
    return key


def uuid_bytes(uuid):
    # 128-bit UUID as it goes over the air: least significant byte first.
    h = uuid.replace("-", "")
    return bytes(int(h[i:i + 2], 16) for i in range(30, -2, -2))


# --- advertising -------------------------------------------------------
def _field(kind, value):
    return bytes((len(value) + 1, kind)) + value


def adv_payload():
    # Flags + complete local name (16 bytes); the UUID goes in the scan response.
    return _field(_ADV_FLAGS, bytes((_LE_GENERAL_NO_BREDR,))) + _field(_ADV_NAME, NAME.encode())


def scan_response():
    return _field(_ADV_UUID128, uuid_bytes(SERVICE_UUID))


def adv_fields(data):
    # Parse an advertising payload into [(type, value)]; raises ValueError.
    out = []
    i = 0
    while i < len(data):
        n = data[i]
        if n == 0 or i + 1 + n > len(data):
            raise ValueError("bad advertising field at %d" % i)
        out.append((data[i + 1], bytes(data[i + 2:i + 1 + n])))
        i += 1 + n
    return out


# --- frame codecs --------------------------------------------------------
def motors_frame(powers):
    # [A, B, C, D] as i8; motors the build lacks read 0.
    out = bytearray(4)
    for i in range(min(4, len(powers))):
        out[i] = powers[i] & 0xFF
    return bytes(out)


def decode_motors(data, count):
    # The first `count` bytes as i8; the command layer checks the range.
    if len(data) < count:
        raise CommandError("Motors write needs at least %d bytes, got %d" % (count, len(data)))
    return [b - 256 if b > 127 else b for b in data[:count]]


def decode_wifi(data):
    # SSID\0PASSWORD -> (ssid, password) bytes; trailing NULs are padding,
    # no separator means an empty password. Sizes and UTF-8 are checked by
    # the command layer.
    if len(data) > _WIFI_MAX:
        raise CommandError("WiFi Config write is %d bytes, at most %d" % (len(data), _WIFI_MAX))
    data = bytes(data)
    end = len(data)
    while end and data[end - 1] == 0:
        end -= 1
    data = data[:end]
    sep = data.find(b"\x00")
    if sep < 0:
        return data, b""
    ssid, password = data[:sep], data[sep + 1:]
    if b"\x00" in password:
        raise CommandError("WiFi Config holds more than one separator")
    return ssid, password


def wifi_log_bytes(data):
    # The raw bytes for the write log, password bytes masked.
    data = bytes(data)
    sep = data.find(b"\x00")
    if sep < 0:
        return _hex(data)
    end = len(data)
    while end > sep + 1 and data[end - 1] == 0:
        end -= 1
    return _hex(data[:sep + 1]) + " **" * (end - sep - 1) + _hex(data[end:], True)


def battery_frame(pct, mv):
    return bytes((pct & 0xFF, (mv >> 8) & 0xFF, mv & 0xFF))


def st_list_frame(ids):
    out = bytearray(_ST_LIST_LEN)
    for i in range(min(_ST_LIST_LEN, len(ids))):
        out[i] = ids[i] & 0xFF
    return bytes(out)


def st_state_frame(st):
    # state.st_state = (id, error, position_raw, load_raw, voltage, temperature)
    sid, err, pos, load, volt, temp = st
    return bytes((sid & 0xFF, err & 0xFF, pos & 0xFF, (pos >> 8) & 0xFF,
                  load & 0xFF, (load >> 8) & 0xFF, volt & 0xFF, temp & 0xFF))


def decode_st_cmd(data):
    # -> (command-layer method name, positional args, description)
    if len(data) != _ST_CMD_LEN:
        raise CommandError("ST Cmd write must be exactly %d bytes, got %d" % (_ST_CMD_LEN, len(data)))
    op, a, b, c, d, e = data
    if op == 0x01:
        return "st_move", (a, b | c << 8, d | e << 8), "move %d to %d speed %d" % (a, b | c << 8, d | e << 8)
    if op == 0x02:
        return "st_torque", (a, b != 0), "torque %d %s" % (a, "on" if b else "off")
    if op == 0x03:
        return "st_setid", (a, b), "setid %d -> %d" % (a, b)
    if op == 0x04:
        return "st_ping", (a,), "ping %d" % a
    if op == 0x05:
        return "st_state", (a,), "state %d" % a
    if op == 0x06:
        frm, to = a or _SCAN_FROM, b or _SCAN_TO
        return "st_scan", (frm, to), "scan %d-%d" % (frm, to)
    if op == 0x07:
        pos, speed = a | b << 8, c | d << 8
        return "st_move_discovered", (pos, speed, e), "move all to %d speed %d acc %d" % (pos, speed, e)
    raise CommandError("ST Cmd opcode 0x%02X unknown (0x01-0x07)" % op)


def _hex(data, lead=False):
    s = " ".join("%02x" % b for b in data)
    return (" " + s) if lead and s else s


# --- the service -----------------------------------------------------------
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
        if key == MOTORS:
            return motors_frame(st.motors)
        if key == BATTERY:  # the same reading as HTTP /battery
            b = self.app.commands.battery()
            return battery_frame(b["percentage"], b["voltage_mv"])
        if key == ST_LIST:
            return st_list_frame(st.st_ids)
        if key == ST_STATE:
            return st_state_frame(st.st_state)
        return bytes(label_len(key))  # write-only: zeroed

    def _changed(self, topic):
        if self.update is None:
            return
        if topic == topics.MOTORS:
            self.update(MOTORS, self.read(MOTORS), True)
        elif topic == topics.ST_IDS:
            self.update(ST_LIST, self.read(ST_LIST), True)
        elif topic == topics.BATTERY:
            self.update(BATTERY, self.read(BATTERY), False)
        elif topic == topics.ST_STATE:
            self.update(ST_STATE, self.read(ST_STATE), False)

    async def write(self, key, data, handle=0):
        # Returns True if applied. A rejected write changes nothing and
        # logs one line; the GATT write itself always succeeds.
        data = bytes(data)
        shown = wifi_log_bytes(data) if key == WIFI else _hex(data)
        self.log("ble: write %s handle 0x%04x len %d: %s" % (label(key), handle, len(data), shown))
        async with self._lock:  # e.g. a rescan finishes before the next write
            try:
                await self._apply(key, data)
                return True
            except CommandError as e:
                self.log("ble: %s write %s: %s" % (label(key), _OUTCOME.get(e.status, "failed"), e.message))
            except Exception as e:  # a fault in one write must not end the service
                self.log("ble: %s write failed: %r" % (label(key), e))
            return False

    async def _apply(self, key, data):
        cmd = self.commands
        if key == MOTORS:
            cmd.set_motor_list(decode_motors(data, len(self.state.motors)))
        elif key == WIFI:
            ssid, password = decode_wifi(data)
            cmd.set_wifi(ssid, password)
        elif key == ST_CMD:
            name, args, what = decode_st_cmd(data)
            result = getattr(cmd, name)(*args)
            if hasattr(result, "send"):
                result = await result
            self.log("ble: st %s -> %s" % (what, _result(result)))
        else:
            raise CommandError("%s is read-only" % label(key))

    def connected(self, who=""):
        self.log("ble: connected %s" % who)

    def disconnected(self, who=""):
        self.log("ble: disconnected %s" % who)
        if self.app.settings.get("ble_disconnect_stop"):
            self.commands.stop_motors("ble disconnect")


def label_len(key):
    for c in CHARACTERISTICS:
        if c[0] == key:
            return c[4]
    return 0


def _result(r):
    if r is None:
        return "ok"
    return repr(r)


async def serve(app):
    # App.start_ble runs this: the board's binding serves the table.
    binding = app.board.ble()
    gatt = Gatt(app)
    try:
        await binding.run(gatt)
    finally:
        gatt.close()
