# esp32motor.release: a cold part is forgotten after its call and loads
# again, whole and working, with the next one.
import sys
import unittest

import esp32motor
from esp32motor import settings

_PART = "esp32motor.settings.text"


class ReleaseTest(unittest.TestCase):
    def test_a_released_part_is_gone_and_loads_again(self):
        from esp32motor.settings import text as first

        self.assertIn(_PART, sys.modules)
        esp32motor.release(_PART)
        self.assertFalse(_PART in sys.modules)
        self.assertFalse("text" in settings.__dict__)
        from esp32motor.settings import text as again

        self.assertIsNot(again, first)
        self.assertIs(sys.modules[_PART], again)
        self.assertIs(settings.text, again)

    def test_releasing_a_part_not_loaded_changes_nothing(self):
        esp32motor.release(_PART)
        before = sorted(sys.modules)
        esp32motor.release(_PART)
        esp32motor.release("esp32motor.no_such_part")
        self.assertEqual(sorted(sys.modules), before)
        self.assertIn("esp32motor.settings", sys.modules)


class ColdTest(unittest.TestCase):
    # esp32motor.cold(part, name, *args): a forwarding stub's call of a cold
    # part; the part is released whether the function returned or raised,
    # unless it was loaded before the call (its loader releases it).
    def test_the_part_is_released_after_an_answer_and_after_an_error(self):
        from esp32motor.errors import CommandError

        esp32motor.release(_PART)
        self.assertEqual(esp32motor.cold(_PART, "from_text", "motor_timeout_ms", "250"), 250)
        self.assertFalse(_PART in sys.modules)
        with self.assertRaises(CommandError):
            esp32motor.cold(_PART, "from_text", "motor_timeout_ms", "soon")
        self.assertFalse(_PART in sys.modules)

    def test_a_part_loaded_before_the_call_stays_for_its_loader(self):
        from esp32motor.settings import text

        try:
            self.assertEqual(esp32motor.cold(_PART, "from_text", "motor_timeout_ms", "250"), 250)
            self.assertIs(sys.modules[_PART], text)  # the same module: not loaded again
        finally:
            esp32motor.release(_PART)
