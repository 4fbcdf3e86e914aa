# Safe-mode decisions and the boot record file.
import unittest

from esp32motor.safety import Boot
from esp32motor.safety import enter
from esp32motor.ota.appslot import FILE
from helpers import AsyncTestCase, make_app, spin, tempdir


def crash_boot(b, cause="soft"):
    why = b.start(cause, False)
    b.exited(True, 5000, ValueError("x"))
    return why


class DecisionTest(unittest.TestCase):
    # Each boot reads the record the last one left (a fresh Boot on the folder).
    def setUp(self):
        self.dir = tempdir()

    def boot(self):
        return Boot(self.dir)

    def test_three_early_crashes_enter_safe_mode(self):
        for _ in range(3):
            self.assertIsNone(crash_boot(self.boot()))
        b = self.boot()
        self.assertEqual(b.rec["crashes"], 3)
        why = b.start("soft", False)
        self.assertTrue(why.startswith("the app crashed within 60 s of boot on 3 boots in a row"))
        self.assertTrue("ValueError" in why)
        self.assertFalse(b.rec["running"])
        # Still safe on the next boot, even after a power cycle: the cause is not fixed.
        self.assertIsNotNone(self.boot().start("power", False))

    def test_late_crash_and_healthy_boot(self):
        crash_boot(self.boot())
        crash_boot(self.boot())
        b = self.boot()
        b.start("soft", False)
        b.healthy()  # ran 60 s
        self.assertEqual(b.rec["crashes"], 0)
        b.exited(True, 70000, ValueError())  # crash after 60 s
        self.assertEqual(self.boot().rec["crashes"], 0)

    def test_ctrl_c_and_reboot_neither_count_nor_clear(self):
        crash_boot(self.boot())
        for _ in range(5):
            b = self.boot()
            self.assertIsNone(b.start("soft", False))
            b.exited(False, 1000)  # mpremote's Ctrl-C
        self.assertEqual(self.boot().rec["crashes"], 1)

    def test_reset_without_exit_counts_by_cause(self):
        # The app was in its first 60 s when the chip reset.
        for cause, counted in (("watchdog", 1), ("soft", 1), ("other", 1), ("power", 0), ("hard", 0)):
            self.dir = tempdir()
            b = self.boot()
            b.start("power", False)
            self.assertTrue(b.rec["running"])
            b = self.boot()
            b.start(cause, False)
            self.assertEqual(b.rec["crashes"], counted, cause)

    def test_boot_button(self):
        b = self.boot()
        self.assertEqual(b.start("power", True), "the BOOT button was held at reset")
        self.assertEqual(b.rec["crashes"], 0)
        self.assertIsNone(self.boot().start("power", False))

    def test_message_says_how_to_leave(self):
        lines = enter.explain("because")
        self.assertEqual(lines[0], "SAFE MODE: because.")
        self.assertTrue(enter.LEAVE_HINT in lines[-1])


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
            with open(d + "/" + FILE, "w") as f:
                f.write(junk)
            self.assertIsNone(Boot(d).start("power", False))

    def test_writes_only_on_change(self):
        import os

        d = tempdir()
        b = Boot(d)
        b.start("power", False)
        b.exited(False, 10)
        os.remove(d + "/" + FILE)
        b.exited(False, 10)  # same record: flash is not touched
        self.assertFalse(FILE in os.listdir(d))
        b.healthy()
        b.start("soft", False)
        self.assertTrue(FILE in os.listdir(d))


class ShortHeapTest(AsyncTestCase):
    # The boot record's module is loaded for each write (a cold part): on a
    # board short of heap that load raises MemoryError. Like a flash that
    # refuses the write, it is logged and the app runs on: the mark of a
    # healthy boot 60 s in must not stop a robot that is working.
    def setUp(self):
        import esp32motor.safety as safety

        real = safety.cold

        def cold(part, name, *args):
            if name == "save" and self.short:
                raise MemoryError("memory allocation failed, allocating 1536 bytes")
            return real(part, name, *args)

        self.short = False
        safety.cold = cold
        self.addCleanup(setattr, safety, "cold", real)

    async def test_the_healthy_mark_short_of_heap_keeps_the_app_running(self):
        import asyncio

        app = make_app()
        app.boot = Boot(app.board.storage, app.log)
        self.assertIsNone(app.boot.start("power", False))
        app._done = asyncio.Event()
        task = app.spawn(app.boot_ok)
        self.short = True
        for _ in range(500):
            if task.done():
                break
            await spin(1)
        self.assertTrue(task.done())
        self.assertEqual((app.failure, app.exit_reason), (None, None))
        self.assertEqual(app.logs[-1], "safe mode: cannot write boot record (memory allocation failed, allocating 1536 bytes)")
        self.short = False
        # the next write goes out whole, the failed one with it: a reboot now is
        # not counted as a crash (the record said the app was still running)
        app.boot.exited(False, 61000)
        self.assertEqual(Boot(app.board.storage).rec, {"crashes": 0, "running": False})


class BadBoardSettingTest(unittest.TestCase):
    def test_wrong_shape_falls_back_instead_of_a_boot_loop(self):
        from esp32motor.settings import Settings
        from helpers import make_app

        for bad in ({"motor_pins": 5}, {"servo_pin": None, "motor_pins": [[1]]}, {"nope": 1}):
            app = make_app("two_motor")
            Settings(app.board.storage).update({"board": bad})
            from esp32motor.app import App

            logs = []
            again = App(app.board, log=logs.append)
            self.assertEqual(again.cfg.motor_pins, ((25, 21, 17), (26, 22, 23)))  # two_motor defaults
            self.assertTrue(logs[0].startswith("board: invalid configuration"), logs)
