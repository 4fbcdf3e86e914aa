# BLE GATT frames, advertising payloads and write handlers (CPython and VM).
import unittest

from esp32motor import ble as g
from esp32motor.ble import admin as a
from esp32motor.errors import CommandError
from esp32motor.wiring import init_st
from helpers import AsyncTestCase, make_app

SEED_TABLE = (
    # name, UUID, access, length as the API reference's characteristic table
    ("Motors", "E3910003-4567-4321-ABCD-ABCDEF012345", "RWN", 4),
    ("WiFi Config", "E3910004-4567-4321-ABCD-ABCDEF012345", "W", 97),
    ("Battery", "E3910006-4567-4321-ABCD-ABCDEF012345", "R", 3),
    ("ST List", "E3910011-4567-4321-ABCD-ABCDEF012345", "RN", 16),
    ("ST Cmd", "E3910012-4567-4321-ABCD-ABCDEF012345", "W", 6),
    ("ST State", "E3910013-4567-4321-ABCD-ABCDEF012345", "R", 8),
)


def adv_fields(data):
    # An advertising payload as [(type, value)]; raises ValueError.
    out = []
    i = 0
    while i < len(data):
        n = data[i]
        if n == 0 or i + 1 + n > len(data):
            raise ValueError("bad advertising field at %d" % i)
        out.append((data[i + 1], bytes(data[i + 2:i + 1 + n])))
        i += 1 + n
    return out


class TableTest(unittest.TestCase):
    def test_table_matches_seed(self):
        got = tuple((c[1], c[2], c[3], c[4]) for c in g.CHARACTERISTICS)
        self.assertEqual(got, SEED_TABLE)
        self.assertEqual(g.SERVICE_UUID, "E3910040-4567-4321-ABCD-ABCDEF012345")
        self.assertEqual(g.NAME, "ESP32 Motor")

    def test_receive_buffers_exceed_longest_valid_write(self):
        for key, label, uuid, props, length, buf in g.CHARACTERISTICS:
            if "W" in props:
                self.assertTrue(buf > length, label)
        self.assertTrue(dict((c[0], c[5]) for c in g.CHARACTERISTICS)[g.WIFI] >= 98)

    def test_uuid_bytes_little_endian(self):
        b = g.scan_response()[2:]
        self.assertEqual(len(b), 16)
        self.assertEqual(b[0], 0x45)
        self.assertEqual(b[15], 0xE3)
        self.assertEqual(bytes(reversed(b)), bytes.fromhex("E391004045674321ABCDABCDEF012345"))


class AdvertisingTest(unittest.TestCase):
    def test_adv_data_flags_and_complete_name(self):
        adv = g.adv_payload()
        self.assertEqual(adv, b"\x02\x01\x06\x0c\x09ESP32 Motor")
        self.assertTrue(len(adv) <= 31)
        fields = adv_fields(adv)
        self.assertEqual(fields, [(0x01, b"\x06"), (0x09, b"ESP32 Motor")])
        flags = fields[0][1][0]
        self.assertTrue(flags & 0x02)  # LE General Discoverable
        self.assertTrue(flags & 0x04)  # BR/EDR not supported
        self.assertFalse(flags & 0x01)  # not limited

    def test_scan_response_holds_the_128_bit_uuid(self):
        resp = g.scan_response()
        self.assertEqual(len(resp), 18)
        self.assertTrue(len(resp) <= 31)
        self.assertEqual(adv_fields(resp), [(0x07, bytes.fromhex("452301EFCDABCDAB21436745400091E3"))])
        self.assertEqual(resp[:2], b"\x11\x07")

    def test_adv_fields_rejects_truncated(self):
        with self.assertRaises(ValueError):
            adv_fields(b"\x05\x09ab")


class FrameTest(unittest.TestCase):
    def test_motors_frame(self):
        f = g.frame
        self.assertEqual(f(g.MOTORS, [10, -10, 100, -100]), bytes([10, 246, 100, 156]))
        self.assertEqual(f(g.MOTORS, [-1, 2]), bytes([255, 2, 0, 0]))  # two_motor: C, D read 0
        self.assertEqual(f(g.MOTORS, [0, 0, 0, 0]), bytes(4))

    def test_write_only_frames_are_zeroed(self):
        self.assertEqual(g.frame(g.WIFI, ()), bytes(97))
        self.assertEqual(g.frame(g.ST_CMD, ()), bytes(6))

    def test_decode_wifi(self):
        self.assertEqual(a.decode_wifi(b"MyNetwork\x00secret123"), (b"MyNetwork", b"secret123"))
        self.assertEqual(a.decode_wifi(b"OpenNet"), (b"OpenNet", b""))
        self.assertEqual(a.decode_wifi(b"OpenNet\x00"), (b"OpenNet", b""))
        self.assertEqual(a.decode_wifi(b"Net\x00pw\x00\x00\x00"), (b"Net", b"pw"))
        self.assertEqual(a.decode_wifi(b"My Net\x00pass word"), (b"My Net", b"pass word"))
        self.assertEqual(a.decode_wifi(b"\x00pw"), (b"", b"pw"))  # empty SSID: command layer rejects
        self.assertEqual(a.decode_wifi(b"s" * 32 + b"\x00" + b"p" * 64), (b"s" * 32, b"p" * 64))
        for bad in (b"s" * 32 + b"\x00" + b"p" * 65, b"\x00" * 98, b"a\x00b\x00c"):
            with self.assertRaises(CommandError):
                a.decode_wifi(bad)

    def test_wifi_log_masks_password(self):
        self.assertEqual(a.log_bytes(g.WIFI, b"Ab\x00xyz"), "41 62 00 ** ** **")
        self.assertEqual(a.log_bytes(g.WIFI, b"Ab\x00xy\x00\x00"), "41 62 00 ** ** 00 00")
        self.assertEqual(a.log_bytes(g.WIFI, b"Ab"), "41 62")
        self.assertFalse("78" in a.log_bytes(g.WIFI, b"Ab\x00xxxx"))

    def test_battery_frame(self):
        self.assertEqual(g.frame(g.BATTERY, (57, 11720)), bytes([57, 11720 >> 8, 11720 & 0xFF]))
        self.assertEqual(g.frame(g.BATTERY, (57, 11720)), b"\x39\x2d\xc8")
        self.assertEqual(g.frame(g.BATTERY, (0, 0)), bytes(3))

    def test_st_list_frame(self):
        self.assertEqual(g.frame(g.ST_LIST, []), bytes(16))
        self.assertEqual(g.frame(g.ST_LIST, [1, 2, 7]), bytes([1, 2, 7] + [0] * 13))
        self.assertEqual(g.frame(g.ST_LIST, list(range(1, 21))), bytes(range(1, 17)))

    def test_st_state_frame(self):
        self.assertEqual(g.frame(g.ST_STATE, (3, 0, 2048, 0x0123, 120, 35)),
                         bytes([3, 0, 0x00, 0x08, 0x23, 0x01, 120, 35]))
        self.assertEqual(g.frame(g.ST_STATE, (9, 0xFF, 0, 0, 0, 0)), bytes([9, 0xFF, 0, 0, 0, 0, 0, 0]))
        self.assertEqual(g.frame(g.ST_STATE, (0, 0, 0, 0, 0, 0)), bytes(8))

    def test_decode_st_cmd(self):
        d = a.decode_st_cmd
        self.assertEqual(d(bytes([1, 3, 0x00, 0x08, 0xE8, 0x03]))[:2], ("st_move", (3, 2048, 1000)))
        self.assertEqual(d(bytes([2, 3, 1, 0, 0, 0]))[:2], ("st_torque", (3, True)))
        self.assertEqual(d(bytes([2, 3, 0, 0, 0, 0]))[:2], ("st_torque", (3, False)))
        self.assertEqual(d(bytes([2, 3, 7, 0, 0, 0]))[:2], ("st_torque", (3, True)))
        self.assertEqual(d(bytes([3, 3, 9, 0, 0, 0]))[:2], ("st_setid", (3, 9)))
        self.assertEqual(d(bytes([4, 5, 0, 0, 0, 0]))[:2], ("st_ping", (5,)))
        self.assertEqual(d(bytes([5, 5, 0, 0, 0, 0]))[:2], ("st_state", (5,)))
        self.assertEqual(d(bytes([6, 0, 0, 0, 0, 0]))[:2], ("st_scan", (1, 20)))
        self.assertEqual(d(bytes([6, 2, 9, 0, 0, 0]))[:2], ("st_scan", (2, 9)))
        self.assertEqual(d(bytes([6, 0, 9, 0, 0, 0]))[:2], ("st_scan", (1, 9)))
        self.assertEqual(d(bytes([6, 4, 0, 0, 0, 0]))[:2], ("st_scan", (4, 20)))
        self.assertEqual(d(bytes([7, 0x00, 0x08, 0xE8, 0x03, 50]))[:2], ("st_move_discovered", (2048, 1000, 50)))
        for bad in (b"", bytes(5), bytes([1] * 7), bytes([0, 1, 0, 0, 0, 0]), bytes([8, 1, 0, 0, 0, 0]),
                    bytes([0xFF, 1, 0, 0, 0, 0])):
            with self.assertRaises(CommandError):
                d(bad)


class HandlerTest(AsyncTestCase):
    def setUp(self):
        self.app = make_app("four_motor")
        self.gatt = g.Gatt(self.app)
        self.updates = []
        self.gatt.update = lambda key, frame, notify: self.updates.append((key, frame, notify))

    def tearDown(self):
        self.gatt.close()

    def last_log(self):
        return self.app.logs[-1]

    async def test_motors_write_read_and_notify(self):
        ok = await self.gatt.write(g.MOTORS, bytes([10, 246, 0, 100]), 0x10)
        self.assertTrue(ok)
        self.assertEqual(self.app.state.motors, [10, -10, 0, 100])
        self.assertEqual(self.gatt.read(g.MOTORS), bytes([10, 246, 0, 100]))
        self.assertEqual(self.updates[-1], (g.MOTORS, bytes([10, 246, 0, 100]), True))
        self.assertEqual(self.app.logs[-1], "ble: write Motors handle 0x0010 len 4: 0a f6 00 64")

    async def test_motors_write_decodes_i8_and_ignores_extra_bytes(self):
        self.assertTrue(await self.gatt.write(g.MOTORS, bytes([1, 2, 3, 4, 5])))
        self.assertEqual(self.app.state.motors, [1, 2, 3, 4])
        self.assertTrue(await self.gatt.write(g.MOTORS, bytes([0x9C, 0x64, 0xFF, 0])))
        self.assertEqual(self.app.state.motors, [-100, 100, -1, 0])
        self.assertFalse(await self.gatt.write(g.MOTORS, bytes([1, 2, 3])))
        self.assertEqual(self.last_log(), "ble: Motors write rejected: Motors write needs at least 4 bytes, got 3")
        self.assertFalse(await self.gatt.write(g.MOTORS, bytes([0x80, 0, 0, 0])))  # -128: the command layer's range
        self.assertEqual(self.last_log(), "ble: Motors write rejected: Power must be between -100 and 100")
        self.assertEqual(self.app.state.motors, [-100, 100, -1, 0])

    async def test_motors_changed_elsewhere_are_notified(self):
        self.app.commands.set_motor("b", "-5")
        self.assertEqual(self.updates, [(g.MOTORS, bytes([0, 251, 0, 0]), True)])
        self.assertEqual(self.gatt.read(g.MOTORS), bytes([0, 251, 0, 0]))

    async def test_motor_rejections_change_nothing(self):
        await self.gatt.write(g.MOTORS, bytes([5, 5, 5, 5]))
        applied = self.app.board.bank.applied
        self.updates = []
        for bad in (b"", bytes([1, 2, 3]), bytes([1, 2, 3, 101]), bytes([0x9B, 0, 0, 0]), bytes([0x80, 0, 0, 0])):
            n = len(self.app.logs)
            self.assertFalse(await self.gatt.write(g.MOTORS, bad))
            self.assertEqual(len(self.app.logs), n + 2)  # the write line and one diagnostic
            self.assertTrue("Motors write rejected" in self.last_log(), self.last_log())
        self.assertEqual(self.app.state.motors, [5, 5, 5, 5])
        self.assertEqual(self.app.board.bank.applied, applied)
        self.assertEqual(self.updates, [])

    async def test_wifi_config(self):
        self.assertTrue(await self.gatt.write(g.WIFI, b"My Net\x00pass word", 0x13))
        s = self.app.settings
        self.assertEqual((s.get("wifi_ssid"), s.get("wifi_password")), ("My Net", "pass word"))
        self.assertEqual(self.app.state.flash_message, "WiFi Saved!")
        line = [x for x in self.app.logs if x.startswith("ble: write WiFi")][0]
        self.assertEqual(line, "ble: write WiFi Config handle 0x0013 len 16: 4d 79 20 4e 65 74 00" + " **" * 9)
        self.assertFalse("pass word" in "\n".join(self.app.logs))

    async def test_wifi_rejections(self):
        await self.gatt.write(g.WIFI, b"Home\x00pw")
        self.app.state.flash_message = None
        for bad in (b"", b"\x00pw", b"s" * 33, b"s" * 32 + b"\x00" + b"p" * 65, b"\xff\xfe\x00pw",
                    b"ok\x00\xc3", b"a\x00b\x00c", b"s" * 98):
            self.assertFalse(await self.gatt.write(g.WIFI, bad), bad)
            self.assertTrue("WiFi Config write rejected" in self.last_log())
        s = self.app.settings
        self.assertEqual((s.get("wifi_ssid"), s.get("wifi_password")), ("Home", "pw"))
        self.assertEqual(self.app.state.flash_message, None)

    async def test_battery_four_motor_reads_zero(self):
        self.app.state.battery_mv, self.app.state.battery_pct = 11720, 57
        self.assertEqual(self.gatt.read(g.BATTERY), bytes(3))

    async def test_read_only_and_write_only(self):
        self.assertFalse(await self.gatt.write(g.BATTERY, b"\x01\x02\x03"))
        self.assertEqual(self.gatt.read(g.WIFI), bytes(97))
        self.assertEqual(self.gatt.read(g.ST_CMD), bytes(6))
        self.assertEqual(self.gatt.read(g.ST_LIST), bytes(16))
        self.assertEqual(self.gatt.read(g.ST_STATE), bytes(8))

    async def test_st_cmd_rejections(self):
        for bad in (bytes(5), bytes([4, 1, 0, 0, 0, 0, 0]), bytes([0x08, 1, 0, 0, 0, 0]), bytes([0, 0, 0, 0, 0, 0])):
            self.assertFalse(await self.gatt.write(g.ST_CMD, bad))
            self.assertTrue("ST Cmd write rejected" in self.last_log(), self.last_log())

    async def test_write_log_lines(self):
        await self.gatt.write(g.ST_CMD, bytes([8, 1, 0, 0, 0, 0xAB]), 0x19)
        self.assertEqual(self.app.logs[-2:], ["ble: write ST Cmd handle 0x0019 len 6: 08 01 00 00 00 ab",
                                              "ble: ST Cmd write rejected: ST Cmd opcode 0x08 unknown (0x01-0x07)"])
        await self.gatt.write(g.BATTERY, b"", 0x16)
        self.assertEqual(self.app.logs[-2:], ["ble: write Battery handle 0x0016 len 0: ",
                                              "ble: Battery write rejected: Battery is read-only"])
        self.assertEqual(a.log_bytes(g.ST_CMD, bytes([4, 0, 0, 0, 0, 0])), "04 00 00 00 00 00")

    async def test_disconnect_stops_motors_unless_turned_off(self):
        await self.gatt.write(g.MOTORS, bytes([50, 50, 50, 50]))
        self.gatt.disconnected("peer")
        self.assertEqual(self.app.state.motors, [0, 0, 0, 0])
        self.assertEqual(self.app.state.last_stop, "ble disconnect")
        self.app.settings.update({"ble_disconnect_stop": False})
        await self.gatt.write(g.MOTORS, bytes([50, 50, 50, 50]))
        self.gatt.disconnected("peer")
        self.assertEqual(self.app.state.motors, [50, 50, 50, 50])


class TwoMotorHandlerTest(AsyncTestCase):
    def setUp(self):
        self.app = make_app("two_motor")
        self.gatt = g.Gatt(self.app)

    def tearDown(self):
        self.gatt.close()

    async def test_two_bytes_suffice_and_c_d_are_ignored(self):
        self.assertTrue(await self.gatt.write(g.MOTORS, bytes([20, 236])))
        self.assertEqual(self.app.state.motors, [20, -20])
        self.assertTrue(await self.gatt.write(g.MOTORS, bytes([1, 2, 0x7F, 0x80])))
        self.assertEqual(self.app.state.motors, [1, 2])
        self.assertEqual(self.gatt.read(g.MOTORS), bytes([1, 2, 0, 0]))
        self.assertFalse(await self.gatt.write(g.MOTORS, bytes([1])))
        self.assertFalse(await self.gatt.write(g.MOTORS, bytes([101, 0])))
        self.assertEqual(self.app.state.motors, [1, 2])

    async def test_battery_frame_from_state(self):
        self.app.state.battery_mv, self.app.state.battery_pct = 11720, 57
        self.assertEqual(self.gatt.read(g.BATTERY), bytes([57, 0x2D, 0xC8]))


class StHandlerTest(AsyncTestCase):
    # ST Cmd frames on the simulated board's virtual servos.
    async def ready(self):
        import asyncio

        self.app = make_app("four_motor")
        self.gatt = g.Gatt(self.app)
        self.updates = []
        self.gatt.update = lambda key, frame, notify: self.updates.append((key, frame, notify))
        init_st(self.app)  # the app's wiring: driver and boot scan
        for _ in range(500):
            if self.app.state.st_ids:
                break
            await asyncio.sleep(0)

    def tearDown(self):
        if getattr(self, "app", None):
            self.gatt.close()
            self.app.shutdown("test")

    async def test_rescan_defaults_and_st_list_notify(self):
        await self.ready()
        self.updates = []
        self.assertTrue(await self.gatt.write(g.ST_CMD, bytes([6, 0, 0, 0, 0, 0])))
        self.assertTrue(any("scan 1-20" in x for x in self.app.logs))
        self.assertEqual(self.updates, [(g.ST_LIST, bytes([1, 2, 3] + [0] * 13), True)])
        self.assertTrue(await self.gatt.write(g.ST_CMD, bytes([6, 2, 0, 0, 0, 0])))
        self.assertTrue(any("scan 2-20" in x for x in self.app.logs))
        self.assertEqual(self.gatt.read(g.ST_LIST), bytes([2, 3] + [0] * 14))

    async def test_state_frame_and_no_answer(self):
        await self.ready()
        self.assertTrue(await self.gatt.write(g.ST_CMD, bytes([5, 1, 0, 0, 0, 0])))
        frame = self.gatt.read(g.ST_STATE)
        self.assertEqual(frame[:2], bytes([1, 0]))
        self.assertEqual(frame, g.frame(g.ST_STATE, self.app.state.st_state))
        self.assertFalse(await self.gatt.write(g.ST_CMD, bytes([5, 9, 0, 0, 0, 0])))
        self.assertEqual(self.gatt.read(g.ST_STATE), bytes([9, 0xFF, 0, 0, 0, 0, 0, 0]))
        self.assertTrue("ST Cmd write failed" in self.app.logs[-1], self.app.logs[-1])

    async def test_writes_are_serialized(self):
        # A Motors write queued behind a rescan is applied after the rescan.
        import asyncio

        await self.ready()
        order = []
        self.app.state.subscribe(lambda t: order.append(t) if t in ("st_ids", "motors") else None)
        t1 = asyncio.create_task(self.gatt.write(g.ST_CMD, bytes([6, 0, 0, 0, 0, 0])))
        t2 = asyncio.create_task(self.gatt.write(g.MOTORS, bytes([5, 5, 5, 5])))
        self.assertTrue(await t1)
        self.assertTrue(await t2)
        self.assertEqual(order, ["st_ids", "motors"])
