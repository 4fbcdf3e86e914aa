# app.run on the simulated board: every exit stops the motors with its
# reason, early crashes lead to safe mode, Ctrl-C does not, the watchdog is
# fed by the event loop. (asyncio.run is CPython-only, hence not tests/pure.)
import pytest
from esp32motor import app as app_mod
from esp32motor import safety
from simulator.board import Clock, SimBoard


class CrashingBoard(SimBoard):
    # The hardware layer raises a programming error at start-up.
    crash = True

    def i2c(self, cfg):
        if self.crash:
            raise ValueError("bad pin table")
        return SimBoard.i2c(self, cfg)


class StopAt(SimBoard):
    # Raises `exc` from the event loop once the manual clock reaches `at_ms`,
    # after motor A was set by a "client".
    def __init__(self, *a, at_ms=1000, exc=KeyboardInterrupt, **kw):
        SimBoard.__init__(self, *a, clock=Clock(manual=True), **kw)
        self.at_ms = at_ms
        self.exc = exc
        self.apps = []

    def motor_bank(self, cfg):
        bank = SimBoard.motor_bank(self, cfg)
        return bank

    async def sleep_ms(self, ms):
        await SimBoard.sleep_ms(self, ms)
        if self.clock.now >= self.at_ms:
            raise self.exc()


@pytest.fixture(autouse=True)
def no_radio(monkeypatch):
    # The front ends have their own tests; here only the lifecycle counts.
    monkeypatch.setattr(app_mod.App, "start_ble", lambda self: None)
    monkeypatch.setattr(app_mod.App, "start_http", lambda self: None)


@pytest.fixture
def on_new_app(monkeypatch):
    # on_new_app(fn): fn(app) runs after every App the run loop builds.
    hooks = []
    orig = app_mod.App.__init__

    def init(self, *a, **kw):
        orig(self, *a, **kw)
        for fn in hooks:
            fn(self)

    monkeypatch.setattr(app_mod.App, "__init__", init)
    return hooks.append


def boot_record(path):
    return safety.Boot(str(path)).rec


def test_three_early_crashes_then_safe_mode(tmp_path):
    logs = []
    board = CrashingBoard(str(tmp_path), clock=Clock(manual=True))
    for _ in range(3):
        with pytest.raises(ValueError):
            app_mod.run(board, log=logs.append)
    assert boot_record(tmp_path)["crashes"] == 3
    logs.clear()
    assert app_mod.run(board, log=logs.append) == "safe-mode"
    assert logs[0].startswith("SAFE MODE: the app crashed within 60 s of boot on 3 boots in a row")
    assert any(board.leave_hint in line for line in logs)
    assert board.bank.reading(0) == (0, 0, 0)  # pins driven low, no app
    # Leaving clears the count; with the cause fixed the app runs again.
    safety.Boot(str(tmp_path)).leave()
    board.crash = False
    stop = StopAt(str(tmp_path), at_ms=500)
    with pytest.raises(KeyboardInterrupt):
        app_mod.run(stop, log=logs.append)


def test_ctrl_c_stops_motors_and_is_not_a_crash(tmp_path, on_new_app):
    logs = []
    on_new_app(lambda app: app.commands.set_motor("a", 70))  # a client drives
    for _ in range(4):
        board = StopAt(str(tmp_path), at_ms=2000)
        board.cause = "soft"  # mpremote soft reset
        with pytest.raises(KeyboardInterrupt):
            app_mod.run(board, log=logs.append)
        assert board.bank.reading(0) == (0, 0, 0)
        assert "motors stopped: ctrl-c" in logs
    assert boot_record(tmp_path) == {"crashes": 0, "running": False}


def test_sixty_seconds_clear_the_count(tmp_path):
    b = safety.Boot(str(tmp_path))
    b.start("soft", False)
    b.exited(True, 10, ValueError())
    b.start("soft", False)
    b.exited(True, 10, ValueError())
    # The manual clock jumps by every task's sleep: 120 s leaves many rounds past 60 s.
    board = StopAt(str(tmp_path), at_ms=120000)
    with pytest.raises(KeyboardInterrupt):
        app_mod.run(board, log=lambda *a: None)
    assert boot_record(tmp_path)["crashes"] == 0


def test_boot_button_enters_safe_mode(tmp_path):
    board = SimBoard(str(tmp_path))
    board.boot_held = True
    logs = []
    assert app_mod.run(board, log=logs.append) == "safe-mode"
    assert logs[0] == "SAFE MODE: the BOOT button was held at reset."


def test_unhandled_task_error_stops_motors(tmp_path, on_new_app):
    logs = []
    board = StopAt(str(tmp_path), at_ms=300, exc=RuntimeError)
    on_new_app(lambda app: app.commands.set_motor("b", -40))
    with pytest.raises(RuntimeError):
        app_mod.run(board, log=logs.append)
    assert board.bank.reading(1) == (0, 0, 0)
    assert "motors stopped: error" in logs
    assert boot_record(tmp_path)["crashes"] == 1


def test_watchdog_armed_and_fed_by_the_loop(tmp_path):
    from esp32motor.settings import Settings

    Settings(str(tmp_path)).update({"watchdog_s": 2})
    wdts = []

    class WdtBoard(StopAt):
        def watchdog(self, seconds):
            w = SimBoard.watchdog(self, seconds)
            wdts.append(w)
            return w

    logs = []
    board = WdtBoard(str(tmp_path), at_ms=10000)
    with pytest.raises(KeyboardInterrupt):
        app_mod.run(board, log=logs.append)
    assert [w.seconds for w in wdts] == [2]
    assert wdts[0].feeds > 1  # fed again and again (the period: test_safety)
    assert any("watchdog: still armed" in line for line in logs)


def test_reboot_is_not_a_crash(tmp_path, on_new_app):
    # A requested reboot restarts in-process; the record stays clean.
    board = StopAt(str(tmp_path), at_ms=5000)
    apps = []

    def first_reboots(app):
        apps.append(app)
        if len(apps) == 1:
            orig_run = app.run

            async def run_then_reboot():
                app.commands.reboot("test")
                return await orig_run()

            app.run = run_then_reboot

    on_new_app(first_reboots)
    with pytest.raises(KeyboardInterrupt):
        app_mod.run(board, log=lambda *a: None)
    assert len(apps) == 2 and board.resets == 1
    assert boot_record(tmp_path)["crashes"] == 0
