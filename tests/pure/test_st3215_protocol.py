# The ST3215 codec against every golden vector (made with the official SDK),
# byte for byte; runs on CPython and in the MicroPython VM.
import json
import unittest

from esp32motor.st3215 import api as p
from helpers import DATA

with open(DATA + "/st3215_vectors.json") as _f:
    VECTORS = {}
    for _v in json.load(_f)["vectors"]:
        VECTORS[_v["name"]] = _v


def unhex(text):
    return bytes(int(x, 16) for x in text.split())


def packets(field):
    if field is None:
        return []
    if isinstance(field, list):
        return [unhex(t) for t in field]
    return [unhex(field)]


def built(fn, *args):
    buf = bytearray(p.MAX_PACKET)
    n = fn(buf, *args)
    assert n > 0, n
    return bytes(buf[:n])


def parse(raw, sid=-1, nparams=-1):
    st = p.Status()
    r = p.parse_status(raw, len(raw), sid, nparams, st)
    if r < 0:
        return r, None
    return r, (st[1], st[2], bytes(raw[st[3]:st[3] + st[4]]))


class VectorsTest(unittest.TestCase):
    def tx(self, name):
        return packets(VECTORS[name]["tx"])

    def rx(self, name):
        return packets(VECTORS[name]["rx"])

    def test_every_packet_matches_its_decoding(self):
        # Walk every tx and rx packet of every vector with the parser and
        # compare id, LEN, instruction/error byte and params with the vector.
        for name, v in VECTORS.items():
            for field in ("tx", "rx"):
                if field == "rx" and name == "rx_resync_garbage_prefix":
                    continue  # its decoding frames the garbage; see test_resync_after_garbage
                want = v.get("decoded", {}).get(field)
                if want is None:
                    continue  # covered by its own test
                got = []
                for raw in packets(v[field]):
                    if field == "tx":  # instruction packets may go to 0xFE: frame directly
                        ok = raw[3] + 4 == len(raw) and p.checksum(raw, 2, len(raw) - 1) == raw[-1]
                        got.append((raw[2], raw[3], raw[4], bytes(raw[5:-1])) if ok else p.E_CHECKSUM)
                        continue
                    pos = 0
                    st = p.Status()
                    while True:
                        r = p.parse_status(raw, len(raw), -1, -1, st, pos)
                        if r < 0:
                            if r != p.E_NONE:
                                got.append(r)
                            break
                        got.append((st[1], raw[st[0] + 3], raw[st[0] + 4],
                                    bytes(raw[st[3]:st[3] + st[4]])))
                        pos = r
                expect = []
                for d in want:
                    if not d["checksum_ok"]:
                        expect.append(p.E_CHECKSUM)
                        continue
                    byte4 = d["error"] if field == "rx" else int(d["instruction"].split()[0], 16)
                    expect.append((d["id"], d["length"], byte4, unhex(d["params"])))
                self.assertEqual(got, expect, name)

    def test_ping(self):
        self.assertEqual(built(p.build_ping, 1), self.tx("ping_id1")[0])
        self.assertEqual(parse(self.rx("ping_id1")[0], 1, 0), (6, (1, 0, b"")))
        self.assertEqual(built(p.build_ping, p.BROADCAST), self.tx("broadcast_ping_replies_parsed")[0])

    def test_broadcast_ping_replies_in_order(self):
        raw = self.rx("broadcast_ping_replies_parsed")[0]
        st = p.Status()
        end = p.parse_status(raw, len(raw), -1, 0, st)
        self.assertEqual((end, st[1]), (6, 1))
        end = p.parse_status(raw, len(raw), -1, 0, st, end)
        self.assertEqual((end, st[1]), (12, 2))
        self.assertEqual(p.parse_status(raw, len(raw), -1, 0, st, end), p.E_NONE)

    def test_read_position(self):
        self.assertEqual(built(p.build_read, 1, p.PRESENT_POSITION, 2), self.tx("read_present_position_id1")[0])
        r, (sid, err, data) = parse(self.rx("read_present_position_id1")[0], 1, 2)
        self.assertEqual((sid, err, p.get_u16(data, 0)), (1, 0, 2048))
        r, (sid, err, data) = parse(self.rx("read_present_position_negative_reply")[0], 1, 2)
        self.assertEqual(p.sm_decode(p.get_u16(data, 0), 15), -100)

    def test_read_pos_speed(self):
        self.assertEqual(built(p.build_read, 1, 56, 4), self.tx("read_pos_speed_id1")[0])
        r, (sid, err, data) = parse(self.rx("read_pos_speed_id1")[0], 1, 4)
        self.assertEqual(p.get_u16(data, 0), 1500)
        self.assertEqual(p.sm_decode(p.get_u16(data, 2), 15), -300)

    def test_read_load_negative(self):
        self.assertEqual(built(p.build_read, 1, p.PRESENT_LOAD, 2), self.tx("read_present_load_negative")[0])
        r, (sid, err, data) = parse(self.rx("read_present_load_negative")[0], 1, 2)
        self.assertEqual(p.sm_decode(p.get_u16(data, 0), 10), -100)

    def test_error_byte_reported_raw(self):
        r, (sid, err, data) = parse(self.rx("read_with_error_byte_0x24")[0], 1, 2)
        self.assertEqual((err, p.get_u16(data, 0)), (0x24, 2048))

    def test_write_pos_ex(self):
        self.assertEqual(built(p.build_move, 1, 2048, 1000, 50),
                         self.tx("write_pos_ex_id1_pos2048_speed1000_acc50")[0])
        self.assertEqual(built(p.build_move, 1, -100, 1000, 50),
                         self.tx("write_pos_ex_negative_-100_ftHEAD")[0])
        self.assertEqual(built(p.build_move, 1, 2048, 4095, 50), self.tx("write_pos_ex_speed_4095")[0])
        self.assertEqual(built(p.build_move, 1, 0, 4095, 50), self.tx("write_spec_wheel_speed_4095")[0])
        self.assertEqual(built(p.build_move, 1, 0, -4095, 50), self.tx("write_spec_wheel_speed_-4095")[0])
        self.assertEqual(parse(self.rx("write_pos_ex_id1_pos2048_speed1000_acc50")[0], 1, 0)[1], (1, 0, b""))

    def test_write_goal_position_negative(self):
        data = bytearray(2)
        p.put_u16(data, 0, p.sm_encode(-100, 15))
        self.assertEqual(built(p.build_write, 1, p.GOAL_POSITION, data),
                         self.tx("write_goal_position_-100_feetech_cli")[0])

    def test_reg_write_then_action(self):
        want = self.tx("reg_write_pos_ex_then_action")
        self.assertEqual(built(p.build_move, 1, 1000, 500, 20, p.REG_WRITE), want[0])
        payload = bytearray(p.MOVE_LEN)
        p.move_payload(payload, 0, 1000, 500, 20)
        self.assertEqual(built(p.build_reg_write, 1, p.ACC, payload), want[0])
        self.assertEqual(built(p.build_action), want[1])

    def test_torque_and_calibrate(self):
        self.assertEqual(built(p.build_write_u8, 3, p.TORQUE, 1), self.tx("torque_on_id3")[0])
        self.assertEqual(built(p.build_write_u8, 3, p.TORQUE, 0), self.tx("torque_off_id3")[0])
        self.assertEqual(built(p.build_write, 3, p.TORQUE, b"\x00"), self.tx("torque_off_id3")[0])
        self.assertEqual(parse(self.rx("torque_on_id3")[0], 3, 0)[1], (3, 0, b""))
        self.assertEqual(built(p.build_write_u8, 1, p.TORQUE, p.CALIBRATE),
                         self.tx("calibrate_middle_torque_enable_128")[0])

    def test_sync_write(self):
        want = self.tx("sync_write_pos_ex_ids_1_2_3")[0]
        moves = [(1, 1000, 500, 20), (2, 2048, 1000, 50), (3, 3000, 1500, 100)]
        self.assertEqual(built(p.build_sync_move, moves), want)
        rows = bytearray(3 * p.MOVE_LEN)
        for k, (sid, pos, speed, acc) in enumerate(moves):
            p.move_payload(rows, k * p.MOVE_LEN, pos, speed, acc)
        self.assertEqual(built(p.build_sync_write, p.ACC, p.MOVE_LEN, [1, 2, 3], rows), want)

    def test_sync_read(self):
        want = self.tx("sync_read_present_position_ids_1_2")[0]
        self.assertEqual(built(p.build_sync_read, 56, 2, [1, 2]), want)
        self.assertEqual(built(p.build_sync_read, 56, 2, b"\x01\x02"), want)
        raw = self.rx("sync_read_present_position_ids_1_2")[0]
        got = p.parse_sync_read(raw, len(raw), [1, 2], 2)
        self.assertEqual([p.get_u16(raw, off) for err, off in got], [2048, 1000])
        raw = self.rx("sync_read_missing_id2_order_1_2")[0]
        got = p.parse_sync_read(raw, len(raw), [1, 2], 2)
        self.assertEqual(got[1], None)
        self.assertEqual(p.get_u16(raw, got[0][1]), 2048)

    def test_resync_after_garbage(self):
        r, res = parse(self.rx("rx_resync_garbage_prefix")[0], 1, 2)
        self.assertEqual(res, (1, 0, b"\x00\x08"))

    def test_bad_checksum_rejected(self):
        self.assertEqual(parse(self.rx("rx_bad_checksum")[0], 1, 2), (p.E_CHECKSUM, None))

    def test_timeout_is_no_packet(self):
        self.assertEqual(self.rx("rx_timeout_no_servo"), [])
        self.assertEqual(parse(b"", 1, 2), (p.E_NONE, None))

    def test_wrong_id_and_length_rejected(self):
        good = self.rx("read_present_position_id1")[0]
        self.assertEqual(parse(good, 2, 2)[0], p.E_ID)
        self.assertEqual(parse(good, 1, 0)[0], p.E_LENGTH)
        self.assertEqual(parse(good[:-1], 1, 2)[0], p.E_INCOMPLETE)
        self.assertEqual(parse(b"\xff\xff\x01\x01\x00\xfd", 1)[0], p.E_LENGTH)  # LEN < 2

    def test_id_change_sequence(self):
        want = self.tx("id_change_1_to_7")
        got = [built(p.build_write_u8, 1, p.LOCK, 0), built(p.build_write_u8, 1, p.ID, 7),
               built(p.build_write_u8, 7, p.LOCK, 1)]
        self.assertEqual(got, want)


class SignMagnitudeTest(unittest.TestCase):
    def test_bits(self):
        self.assertEqual(p.sm_encode(-100, 15), 0x8064)
        self.assertEqual(p.sm_encode(-100, 10), 0x0464)
        self.assertEqual(p.sm_encode(-5, 11), 0x0805)
        self.assertEqual(p.sm_decode(0x0805, 11), -5)
        self.assertEqual(p.sm_encode(0, 15), 0)
        self.assertEqual(p.sm_encode(-0, 15), 0)
        self.assertEqual(p.sm_encode(40000, 15), 0x7FFF)  # clamped like the C core
        self.assertEqual(p.sm_encode(-5000, 10), 0x07FF)
        for v in (0, 1, 2047, 4095, -1, -4095, 32767, -32767):
            self.assertEqual(p.sm_decode(p.sm_encode(v, 15), 15), v)

    def test_builders_refuse_bad_arguments(self):
        buf = bytearray(p.MAX_PACKET)
        self.assertEqual(p.build_ping(buf, 255), p.E_ARG)
        self.assertEqual(p.build_ping(bytearray(5), 1), p.E_SPACE)
        self.assertEqual(p.build_sync_read(buf, 56, 2, []), p.E_ARG)
        self.assertEqual(p.build_sync_read(buf, 56, 2, [254]), p.E_ARG)
        self.assertEqual(p.build_sync_move(buf, [(1, 0, 0, 0)] * 32), p.E_ARG)
        self.assertTrue(p.build_sync_move(buf, [(1, 0, 0, 0)] * 31) > 0)
        self.assertEqual(p.build_sync_write(buf, 41, 2, [1], b"\x00"), p.E_ARG)
