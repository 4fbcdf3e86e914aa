# 3S LiPo curve and INA219 register decoding.
import unittest

from esp32motor import battery
from esp32motor.battery import monitor
from simulator.board import SimI2C, SimINA219

CURVE_CASES = (
    (0, 0),
    (8000, 0),
    (9000, 0),
    (11720, 57),  # the seed's example
    (12600, 100),
    (13000, 100),
    (65535, 100),
)


class BatteryTest(unittest.TestCase):
    def test_curve_table(self):
        for mv, pct in CURVE_CASES:
            self.assertEqual(monitor.percentage(mv), pct, mv)

    def test_monotonic_and_bounded(self):
        last = 0
        for mv in range(8500, 13100, 7):
            p = monitor.percentage(mv)
            self.assertTrue(0 <= p <= 100)
            self.assertGreaterEqual(p, last)
            last = p
        self.assertTrue(0 < monitor.percentage(9400) < monitor.percentage(12596) < 100)

    def test_bus_register(self):
        # bits 15..3 are the voltage in 4 mV steps; bits 2..0 are flags
        self.assertEqual(monitor.bus_mv(0x5B92), 11720)
        self.assertEqual(monitor.bus_mv(0x5B90 | 0x07), 11720)
        self.assertEqual(monitor.bus_mv(0xFFF8), 32764)
        self.assertEqual(monitor.bus_mv(0), 0)

    def test_read_over_i2c(self):
        ina = SimINA219(12004)
        i2c = SimI2C({0x40: ina})
        self.assertEqual(monitor.read_mv(i2c, 0x40), 12004)
        with self.assertRaises(OSError):
            monitor.read_mv(i2c, 0x41)

    def test_format(self):
        for mv, text in ((11720, "11.72"), (0, "0.00"), (9005, "9.01"), (12600, "12.60"), (999, "1.00")):
            self.assertEqual(battery.format_volts(mv), text)
