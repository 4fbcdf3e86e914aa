# The rarely written BLE characteristics, WiFi Config and ST Cmd: their
# decoding, write log and handling (the ble face loads this with the first such
# write, so a session that only drives the motors never pays for it).
from binascii import hexlify

from ..commands import ST_SCAN_FROM, ST_SCAN_TO
from ..compat import const, settle
from ..errors import CommandError
from . import CHARACTERISTICS, WIFI

_ST_CMD_LEN = const(6)


def _wifi_max():
    # WiFi Config's length in the table (97: a 32-byte SSID, the separator
    # and a 64-byte password, the settings' limits)
    for row in CHARACTERISTICS:
        if row[0] == WIFI:
            return row[4]


def log_bytes(key, data):
    # The raw bytes for the write log, WiFi Config's password bytes as **.
    sep = data.find(b"\x00") if key == WIFI else -1
    if sep < 0:
        return hexlify(data, " ").decode()
    end = len(data)
    while end > sep + 1 and data[end - 1] == 0:
        end -= 1
    tail = hexlify(data[end:], " ").decode()
    return hexlify(data[:sep + 1], " ").decode() + " **" * (end - sep - 1) + (" " + tail if tail else "")


def decode_wifi(data):
    # SSID\0PASSWORD -> (ssid, password) bytes; trailing NULs are padding,
    # no separator means an empty password. Sizes and UTF-8 are checked by
    # the command layer.
    most = _wifi_max()
    if len(data) > most:
        raise CommandError("WiFi Config write is %d bytes, at most %d" % (len(data), most))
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


def decode_st_cmd(data):
    # -> (command-layer method name, positional args, description)
    if len(data) != _ST_CMD_LEN:
        raise CommandError("ST Cmd write must be exactly %d bytes, got %d" % (_ST_CMD_LEN, len(data)))
    op, a, b, c, d, e = data
    if op == 0x01:
        b, d = b | c << 8, d | e << 8
        return "st_move", (a, b, d), "move %d to %d speed %d" % (a, b, d)
    if op == 0x02:
        return "st_torque", (a, b != 0), "torque %d %s" % (a, "on" if b else "off")
    if op == 0x03:
        return "st_setid", (a, b), "setid %d -> %d" % (a, b)
    if op == 0x04:
        return "st_ping", (a,), "ping %d" % a
    if op == 0x05:
        return "st_state", (a,), "state %d" % a
    if op == 0x06:
        a, b = a or ST_SCAN_FROM, b or ST_SCAN_TO
        return "st_scan", (a, b), "scan %d-%d" % (a, b)
    if op == 0x07:
        a, b = a | b << 8, c | d << 8
        return "st_move_discovered", (a, b, e), "move all to %d speed %d acc %d" % (a, b, e)
    raise CommandError("ST Cmd opcode 0x%02X unknown (0x01-0x07)" % op)


async def apply(gatt, key, data):
    # A WiFi Config or ST Cmd write through the command layer.
    cmd = gatt.commands
    if key == WIFI:
        ssid, password = decode_wifi(data)
        cmd.set_wifi(ssid, password)
        return
    name, args, what = decode_st_cmd(data)
    r = await settle(getattr(cmd, name)(*args))
    gatt.log("ble: st %s -> %s" % (what, "ok" if r is None else repr(r)))
