# The virtual servos (tools/stbus_model.py) answer as ST3215s do: broadcast
# rules, REG_WRITE/ACTION, the EEPROM lock, read-only registers, bad requests.
import unittest

from esp32motor.st3215 import api as p
from simulator.stbus_model import VirtualBus, VirtualStream, packet


def pkt(fn, *args):
    buf = bytearray(p.MAX_PACKET)
    return bytes(buf[:fn(buf, *args)])


class ModelTest(unittest.TestCase):
    def setUp(self):
        self.now = [0]
        self.bus = VirtualBus((1, 2, 3), clock=lambda: self.now[0])

    def test_broadcast_ping_answers_in_id_order(self):
        self.assertEqual(self.bus.feed(pkt(p.build_ping, p.BROADCAST)),
                         packet(1, 0) + packet(2, 0) + packet(3, 0))

    def test_absent_id_and_broadcast_writes_are_silent(self):
        self.assertEqual(self.bus.feed(pkt(p.build_ping, 9)), b"")
        self.assertEqual(self.bus.feed(pkt(p.build_write_u8, p.BROADCAST, p.TORQUE, 1)), b"")
        self.assertTrue(all(s.torque() for s in self.bus.servos.values()))
        self.assertEqual(self.bus.feed(pkt(p.build_read, p.BROADCAST, 56, 2)), b"")

    def test_reg_write_waits_for_action(self):
        self.assertEqual(self.bus.feed(pkt(p.build_move, 2, 1000, 0, 0, p.REG_WRITE)), packet(2, 0))
        s = self.bus.servo(2)
        self.assertEqual(s.t[42] | s.t[43] << 8, 2048)
        self.assertEqual(self.bus.feed(pkt(p.build_action)), b"")
        self.assertEqual(s.t[42] | s.t[43] << 8, 1000)
        self.now[0] += 2000
        self.assertEqual(self.bus.feed(pkt(p.build_read, 2, 56, 2)), packet(2, 0, b"\xe8\x03"))

    def test_sync_read_skips_absent_ids_in_list_order(self):
        got = self.bus.feed(pkt(p.build_sync_read, 63, 1, [3, 9, 1]))
        self.assertEqual(got, packet(3, 0, b"\x1a") + packet(1, 0, b"\x1a"))  # 26 C

    def test_read_only_and_locked_registers(self):
        self.bus.feed(pkt(p.build_write, 1, 3, b"\x00\x00"))      # model number
        self.bus.feed(pkt(p.build_write, 1, 56, b"\x00\x00"))     # present position
        self.bus.feed(pkt(p.build_write_u8, 1, p.MODE, 1))        # EEPROM, locked
        self.assertEqual(self.bus.feed(pkt(p.build_read, 1, 3, 2)), packet(1, 0, b"\x09\x03"))
        self.assertEqual(self.bus.feed(pkt(p.build_read, 1, 56, 2)), packet(1, 0, b"\x00\x08"))
        self.assertEqual(self.bus.servo(1).mode(), 0)
        self.bus.feed(pkt(p.build_write_u8, 1, p.LOCK, 0))
        self.bus.feed(pkt(p.build_write_u8, 1, p.MODE, 1))
        self.assertEqual(self.bus.servo(1).mode(), 1)

    def test_torque_off_is_free_and_a_goal_write_takes_hold(self):
        s = self.bus.servo(1)
        self.assertFalse(s.torque())
        self.bus.feed(pkt(p.build_move, 1, 3000, 0, 0))
        self.assertTrue(s.torque())
        self.bus.feed(pkt(p.build_write_u8, 1, p.TORQUE, 0))
        self.now[0] += 1000
        pos = int(s.pos)
        self.now[0] += 1000
        self.bus.feed(pkt(p.build_ping, 1))
        self.assertEqual(int(s.pos), pos)  # no torque, no motion
        self.assertEqual(s.t[42] | s.t[43] << 8, pos)  # the goal followed: no jump on torque on

    def test_corrupted_request_gets_no_answer(self):
        bad = bytearray(pkt(p.build_ping, 1))
        bad[-1] ^= 1
        self.assertEqual(self.bus.feed(bytes(bad)), b"")
        self.assertEqual(self.bus.feed(pkt(p.build_ping, 1)), packet(1, 0))

    def test_split_and_joined_requests(self):
        two = pkt(p.build_ping, 1) + pkt(p.build_ping, 2)
        self.assertEqual(self.bus.feed(two[:3]), b"")
        self.assertEqual(self.bus.feed(two[3:]), packet(1, 0) + packet(2, 0))

    def test_echo_stream(self):
        st = VirtualStream(self.bus, echo=True)
        req = pkt(p.build_ping, 3)
        st.write(req)
        self.assertEqual(st.read(), req + packet(3, 0))

    def test_fault_rate_drops_or_corrupts(self):
        bus = VirtualBus((1,), fault_rate=1.0, seed=5)
        good = packet(1, 0)
        for _ in range(20):
            self.assertNotEqual(bus.feed(pkt(p.build_ping, 1)), good)
        self.assertEqual(bus.faults, 20)
