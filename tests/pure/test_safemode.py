# Safe-mode decisions and the boot record file.
import unittest

from esp32motor import safemode, safemode_enter
from esp32motor.safemode import Boot, on_boot, on_exit, on_healthy
from support import tempdir


def crash_boot(rec, cause="soft"):
    rec, why = on_boot(rec, cause, False)
    return on_exit(rec, True, 5000, ValueError("x")), why


class DecisionTest(unittest.TestCase):
    def test_three_early_crashes_enter_safe_mode(self):
        rec = {}
        for _ in range(3):
            rec, why = crash_boot(rec)
            self.assertIsNone(why)
        self.assertEqual(rec["crashes"], 3)
        rec, why = on_boot(rec, "soft", False)
        self.assertTrue(why.startswith("the app crashed within 60 s of boot on 3 boots in a row"))
        self.assertTrue("ValueError" in why)
        self.assertFalse(rec["running"])
        # Still safe on the next boot, even after a power cycle: the cause is not fixed.
        self.assertIsNotNone(on_boot(rec, "power", False)[1])

    def test_late_crash_and_healthy_boot(self):
        rec, _ = crash_boot({})
        rec, _ = crash_boot(rec)
        rec, why = on_boot(rec, "soft", False)
        rec = on_healthy(rec)  # ran 60 s
        self.assertEqual(rec["crashes"], 0)
        rec = on_exit(rec, True, 70000, ValueError())  # crash after 60 s
        self.assertEqual(rec["crashes"], 0)

    def test_ctrl_c_and_reboot_neither_count_nor_clear(self):
        rec, _ = crash_boot({})
        for _ in range(5):
            rec, why = on_boot(rec, "soft", False)
            self.assertIsNone(why)
            rec = on_exit(rec, False, 1000)  # mpremote's Ctrl-C
        self.assertEqual(rec["crashes"], 1)

    def test_reset_without_exit_counts_by_cause(self):
        # The app was in its first 60 s when the chip reset.
        for cause, counted in (("watchdog", 1), ("soft", 1), ("other", 1), ("power", 0), ("hard", 0)):
            rec, _ = on_boot({}, "power", False)
            self.assertTrue(rec["running"])
            rec, _ = on_boot(rec, cause, False)
            self.assertEqual(rec["crashes"], counted, cause)

    def test_boot_button(self):
        rec, why = on_boot({}, "power", True)
        self.assertEqual(why, "the BOOT button was held at reset")
        self.assertEqual(rec["crashes"], 0)
        self.assertIsNone(on_boot(rec, "power", False)[1])

    def test_message_says_how_to_leave(self):
        lines = safemode_enter.explain("because")
        self.assertEqual(lines[0], "SAFE MODE: because.")
        self.assertTrue(safemode_enter.LEAVE_HINT in lines[-1])


class BootFileTest(unittest.TestCase):
    def test_survives_restarts_and_leave(self):
        d = tempdir()
        for _ in range(3):
            b = Boot(d)
            self.assertIsNone(b.start("soft", False))
            b.exited(True, 100, OSError())
        b = Boot(d)
        self.assertIsNotNone(b.start("soft", False))
        Boot(d).leave()
        self.assertIsNone(Boot(d).start("soft", False))

    def test_corrupt_record_is_a_fresh_start(self):
        d = tempdir()
        for junk in ("{", "[]", ""):
            with open(d + "/" + safemode.FILE, "w") as f:
                f.write(junk)
            self.assertIsNone(Boot(d).start("power", False))

    def test_writes_only_on_change(self):
        import os

        d = tempdir()
        b = Boot(d)
        b.start("power", False)
        b.exited(False, 10)
        os.remove(b.path)
        b.exited(False, 10)  # same record: flash is not touched
        self.assertFalse(safemode.FILE in os.listdir(d))
        b.healthy()
        b.start("soft", False)
        self.assertTrue(safemode.FILE in os.listdir(d))


class BadBoardSettingTest(unittest.TestCase):
    def test_wrong_shape_falls_back_instead_of_a_boot_loop(self):
        from esp32motor.settings import Settings
        from support import make_app

        for bad in ({"motor_pins": 5}, {"servo_pin": None, "motor_pins": [[1]]}, {"nope": 1}):
            app = make_app("two_motor")
            Settings(app.board.storage).update({"board": bad})
            from esp32motor.app import App

            logs = []
            again = App(app.board, log=logs.append)
            self.assertEqual(again.cfg.motor_pins, ((25, 21, 17), (26, 22, 23)))  # two_motor defaults
            self.assertTrue(logs[0].startswith("board: invalid configuration"), logs)
