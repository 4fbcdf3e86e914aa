# The firmware version everywhere a user looks (boot log, `version`,
# `status`, /state), forgetting WiFi credentials, and a factory reset after
# which the simulated board boots as a new one.
import json
import time

from esp32motor import VERSION
from support.sim_proc import Sim


def test_version_in_the_boot_log_the_console_and_state(tmp_path, runtime):
    sim = Sim(tmp_path, "--motors", "two", runtime=runtime)
    try:
        first = sim.log().splitlines()[0]
        impl = {"cpython": "CPython", "micropython": "MicroPython"}[runtime]
        assert first.startswith("esp32motor %s (%s " % (VERSION, impl)) and first.endswith(", two_motor)")
        assert sim.say("version") == "version: " + first
        sim.p.stdin.write(b"status\n")
        sim.p.stdin.flush()
        sim.wait_for("  firmware: esp32motor %s" % VERSION, where="out")
        s = sim.get("/state")[1]
        assert s["version"] == VERSION
        assert {"config", "motors", "servo", "battery", "radio", "st", "last_stop"} <= set(s)  # the reference's stay
    finally:
        sim.stop()


def test_wifi_forget_erases_the_credentials(tmp_path, runtime):
    sim = Sim(tmp_path, runtime=runtime)
    try:
        assert sim.say("wifi HomeNet s3cretpw").startswith("wifi: credentials saved for 'HomeNet'")
        assert sim.say("wifi-forget") == "wifi: credentials for 'HomeNet' erased; the next boot has none (BLE fallback)"
        got = sim.get("/settings")[1]
        assert (got["wifi_ssid"], got["wifi_password"]) == ("", "")
        stored = json.loads((tmp_path / "settings.json").read_text())
        assert stored["wifi_ssid"] == "" and stored["wifi_password"] == ""
        assert sim.say("wifi-forget") == "wifi: no credentials were stored"
        assert sim.say("reboot") == "rebooting"
        sim.wait_for("wifi: no credentials stored")
        sim.wait_for("radio: BLE advertising for this boot")
    finally:
        sim.stop()


def test_factory_reset_asks_first_then_the_board_boots_as_new(tmp_path, runtime):
    fresh = Sim(tmp_path / "fresh", runtime=runtime)
    try:
        new_settings = fresh.get("/settings")[1]
        new_state = fresh.get("/state")[1]
    finally:
        fresh.stop()
    used = tmp_path / "used"
    sim = Sim(used, runtime=runtime)
    try:
        for line in ("set motor_timeout_ms 500", "set api_token s3cret", "set hostname robot-1",
                     "set ble_disconnect_stop 0", "set watchdog_s 0", "wifi HomeNet pw12345678"):
            assert not sim.say(line).startswith("error"), line
        assert sim.get("/settings", {"Authorization": "Bearer s3cret"})[1]["motor_timeout_ms"] == 500
        ask = sim.say("factory-reset")
        assert "factory-reset yes" in ask and "erases every setting" in ask
        assert sim.get("/settings", {"Authorization": "Bearer s3cret"})[1]["hostname"] == "robot-1"  # nothing yet
        assert sim.say("factory-reset please").startswith("error: confirm with: factory-reset yes")
        n = sim.log().count("HTTP on")
        assert sim.say("factory-reset yes") == "factory-reset: every setting is back to its default, rebooting"
        sim.wait_for("rebooting: factory reset")

        end = time.time() + 20
        while sim.log().count("HTTP on") <= n:
            assert time.time() < end, sim.log()
            time.sleep(0.05)
        assert sim.get("/settings")[1] == new_settings  # no token needed any more
        s = sim.get("/state")[1]
        assert (s["radio"], s["config"], s["version"]) == (new_state["radio"], new_state["config"], VERSION)
        assert json.loads((used / "settings.json").read_text()) == {}
        assert json.loads((used / "boot.json").read_text())["crashes"] == 0
    finally:
        sim.stop()


def test_factory_reset_keeps_what_describes_the_hardware(tmp_path):
    (tmp_path / "settings.json").write_text(json.dumps(
        {"motor_mode": "two_motor", "board": {"st_echo": True}, "api_token": "x", "radio_mode": "wifi"}))
    from esp32motor.commands.factory import reset
    from esp32motor.safety import Boot
    from esp32motor.settings import Settings

    s = Settings(str(tmp_path))
    assert reset(s, Boot(str(tmp_path))) == ["board", "motor_mode"]
    assert json.loads((tmp_path / "settings.json").read_text()) == {"motor_mode": "two_motor",
                                                                    "board": {"st_echo": True}}
    assert s.get("api_token") == "" and s.get("radio_mode") == "ble"
