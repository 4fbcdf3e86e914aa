# The one integer parser, Rust str::parse semantics.
import unittest

from esp32motor.parse import parse_int

ACCEPTED = (
    ("i8", "5", 5),
    ("i8", "+5", 5),
    ("i8", "-0", 0),
    ("i8", "007", 7),
    ("i8", "-100", -100),
    ("i8", "127", 127),
    ("i8", "-128", -128),
    ("i8", "+0", 0),
    ("u8", "180", 180),
    ("u8", "+180", 180),
    ("u8", "0000000000000000000000001", 1),
    ("u16", "4095", 4095),
    ("u16", "65535", 65535),
)
REJECTED = (
    ("i8", ""),
    ("i8", "+"),
    ("i8", "-"),
    ("i8", "--5"),
    ("i8", "+-5"),
    ("i8", "5.0"),
    ("i8", " 5"),
    ("i8", "5 "),
    ("i8", "0x10"),
    ("i8", "1e2"),
    ("i8", "128"),
    ("i8", "-129"),
    ("i8", "1_0"),
    ("i8", "\u0665"),  # Arabic-Indic five: Python's int() would take it
    ("i8", "99999999999999999999999999999999"),
    ("u8", "-0"),  # no sign for unsigned types, as in Rust
    ("u8", "-5"),
    ("u8", "256"),
    ("u8", "abc"),
    ("u16", "65536"),
    ("u16", "\n1"),
)


class ParseTest(unittest.TestCase):
    def test_accepted(self):
        for kind, text, value in ACCEPTED:
            self.assertEqual(parse_int(text, kind), value, (kind, text))

    def test_rejected(self):
        for kind, text in REJECTED:
            self.assertIsNone(parse_int(text, kind), (kind, text))

    def test_non_text(self):
        self.assertIsNone(parse_int(None, "i8"))
        self.assertIsNone(parse_int(5, "i8"))
