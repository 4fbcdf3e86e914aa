# The simulator's first-hour traps: a busy HTTP port, safe mode entered by
# crashes or the BOOT button, a stored BLE mode. Each says what it is and
# names the command that gets out of it, for the way the simulator was
# started (make sim or tools/sim.py).
import json
import os
import socket
import subprocess
import sys

import pytest

from support.sim_proc import ROOT, Sim, free_port

SIM = os.path.join(ROOT, "tools", "sim.py")


def flags(runtime):
    # tools/sim.py's flag for the runtime (the hints repeat it)
    return [] if runtime == "cpython" else ["--runtime", runtime]


def run_sim(args, env=None, timeout=60, stdin=b""):
    e = dict(os.environ)
    e.pop("SIM_VIA", None)
    e.update(env or {})
    return subprocess.run([sys.executable, SIM] + args, cwd=ROOT, env=e, input=stdin,
                          capture_output=True, timeout=timeout)


def test_busy_port_is_one_line_a_nonzero_exit_and_no_crash(tmp_path, runtime):
    port = free_port()
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        s.listen()
        for _ in range(4):  # more than the three crashes that would mean safe mode
            r = run_sim(flags(runtime) + ["--state-dir", str(tmp_path), "--http-port", str(port), "--exit-at-eof"])
            assert r.returncode == 2
            err = r.stderr.decode().strip()
            assert "\n" not in err and "Traceback" not in err
            assert err.startswith("sim: 127.0.0.1:%d is in use" % port)
            assert "--http-port %d" % (port + 1) in err
            assert r.stdout == b""
    assert not os.path.exists(tmp_path / "boot.json")  # the app never started: no crash counted
    # The port free again: the simulator runs at once.
    sim = Sim(tmp_path, runtime=runtime)
    try:
        assert sim.get("/health") == (200, {"healthy": True})
    finally:
        sim.stop()


def crashed_three_times(state):
    (state / "boot.json").write_text(json.dumps({"crashes": 3, "running": False, "last": "ValueError"}))


def test_safe_mode_names_the_tools_sim_command_that_leaves_it(tmp_path, runtime):
    crashed_three_times(tmp_path)
    args = flags(runtime) + ["--state-dir", str(tmp_path), "--http-port", str(free_port()), "--motors", "two"]
    r = run_sim(args)
    log = (r.stdout + r.stderr).decode()
    assert r.returncode == 3, log
    assert "SAFE MODE: the app crashed within 60 s of boot on 3 boots in a row (last: ValueError)." in log
    hint = log.splitlines()[-1].strip()
    assert hint.endswith("tools/sim.py " + " ".join(args) + " --leave-safe-mode")
    # The hint as printed works.
    sim = Sim(tmp_path, "--motors", "two", "--leave-safe-mode", runtime=runtime)
    try:
        assert sim.get("/config")[1]["motor_mode"] == "two_motor"
    finally:
        sim.stop()


def test_safe_mode_under_make_sim_names_make_sim(tmp_path, runtime):
    crashed_three_times(tmp_path)
    args = flags(runtime) + ["--state-dir", str(tmp_path), "--http-port", str(free_port())]
    log = (lambda r: (r.stdout + r.stderr).decode())(run_sim(args, env={"SIM_VIA": "make"}))
    assert "  make sim SIM_ARGS='%s --leave-safe-mode'" % " ".join(args) in log
    assert "tools/sim.py" not in log


def test_held_boot_button_says_to_start_without_it(tmp_path, runtime):
    args = flags(runtime) + ["--state-dir", str(tmp_path), "--http-port", str(free_port())]
    for env, want in ((None, "tools/sim.py " + " ".join(args)), ({"SIM_VIA": "make"}, "make sim SIM_ARGS='%s'" % " ".join(args))):
        r = run_sim(args + ["--hold-boot"], env=env)
        log = (r.stdout + r.stderr).decode()
        assert "SAFE MODE: the BOOT button was held at reset." in log
        assert "To start the app again:" in log and "settings.json" not in log
        assert log.splitlines()[-1].strip().endswith(want) and "--hold-boot" not in log.splitlines()[-1]


def store_mode(state, runtime, verb, logged):
    # The console's `ble` or `wi` stores the boot mode in state.
    sim = Sim(state, runtime=runtime)
    try:
        assert sim.say(verb) == "radio: %s boot mode stored, rebooting" % ("wifi" if verb == "wi" else verb)
        sim.wait_for(logged)
    finally:
        sim.stop()


def sim_line(r):
    # The simulator's own line in a finished run's log.
    return [x for x in r.stderr.decode().splitlines() if x.startswith("sim: ")][0]


def test_stored_ble_mode_is_announced_with_the_ways_out(tmp_path, runtime):
    store_mode(tmp_path, runtime, "ble", "radio: BLE mode")
    # Started again, even with --radio wifi: it says why there is no HTTP.
    port = free_port()
    line = sim_line(run_sim(flags(runtime) + ["--state-dir", str(tmp_path), "--http-port", str(port), "--radio",
                                              "wifi", "--exit-at-eof"]))
    assert "holds BLE as the boot mode" in line and "`wi`" in line and "--factory-reset" in line
    r = run_sim(flags(runtime) + ["--state-dir", str(tmp_path), "--exit-at-eof"], env={"SIM_VIA": "make"})
    assert "make sim-reset" in r.stderr.decode()
    # `wi` gets out of it; so does starting from factory state.
    sim = Sim(tmp_path, http=False, runtime=runtime)
    try:
        assert sim.say("wi").startswith("radio: wifi boot mode stored, rebooting")
        sim.wait_for("HTTP on http://127.0.0.1:%d/" % sim.port)
        sim.say("ble")
    finally:
        sim.stop()
    sim = Sim(tmp_path, "--factory-reset", runtime=runtime)
    try:
        assert sim.get("/state")[1]["radio"]["mode"] == "wifi"
        assert "holds BLE" not in sim.log()
    finally:
        sim.stop()


@pytest.mark.cpython_only("the unix port refuses --radio ble in one line (no BLE there)")
def test_radio_ble_over_a_stored_wifi_mode_says_it_does_not_apply(tmp_path, runtime):
    # After `wi` (the README's first boot, or its console table) the state
    # dir holds WiFi, so --radio ble (the BLE recipe's flag) does not apply:
    # the simulator says so instead of booting WiFi without a word.
    store_mode(tmp_path, runtime, "wi", "rebooting: radio mode wifi")
    line = sim_line(run_sim(["--state-dir", str(tmp_path), "--http-port", str(free_port()), "--radio", "ble",
                             "--exit-at-eof"]))
    assert "holds WiFi as the boot mode" in line and "--radio ble does not apply" in line, line
    assert "`ble`" in line and "--radio ble --exit-at-eof --factory-reset" in line, line
    r = run_sim(["--state-dir", str(tmp_path), "--radio", "ble", "--exit-at-eof"], env={"SIM_VIA": "make"})
    assert "make sim-reset" in r.stderr.decode()
    # Without --radio ble, or from factory state, there is nothing to say.
    r = run_sim(["--state-dir", str(tmp_path), "--http-port", str(free_port()), "--exit-at-eof"])
    assert "sim: " not in r.stderr.decode()
    r = run_sim(["--state-dir", str(tmp_path), "--radio", "ble", "--factory-reset", "--exit-at-eof"])
    assert "sim: " not in r.stderr.decode() and "radio: BLE mode" in r.stderr.decode()


ECHO_HINT = "st3215: the replies are our own requests echoed back (one-wire bus): set the board option st_echo"


@pytest.mark.cpython_only("--stbus opens a pyserial port; the unix port has no pyserial")
@pytest.mark.serial("the virtual bus on a loaded host echoes late, which reads as more servos (conftest.py)")
def test_an_echoing_bus_without_st_echo_is_named_and_st_echo_fixes_it(tmp_path, stbus, runtime):
    sim = Sim(tmp_path / "a", "--stbus", stbus("--ids", "1,2,3", "--echo"), runtime=runtime)
    try:
        sim.wait_for(ECHO_HINT)
        assert sim.log().count(ECHO_HINT) == 1  # said once
    finally:
        sim.stop()
    # 200 ms for a reply, not 50: an echo later than the timeout (the virtual
    # bus on a loaded host) is read by the retry as its own and the retry's
    # echo as the reply, a phantom id (the driver's matter, not this test's)
    sim = Sim(tmp_path / "b", "--stbus", stbus("--ids", "1,2,3", "--echo"), "--st-echo", "--stbus-timeout-ms", "200",
              runtime=runtime)
    try:
        assert sim.say("st list") == "st: ids 1 2 3"
        assert ECHO_HINT not in sim.log()
        assert "sim: board options stored in " in sim.log()
        assert json.loads((tmp_path / "b" / "settings.json").read_text())["board"] == {"st_echo": True}
    finally:
        sim.stop()


def test_board_options_as_a_deploy_stores_them(tmp_path, runtime):
    (tmp_path / "board.json").write_text(json.dumps({"oled_addr": 61}))
    sim = Sim(tmp_path, "--board", str(tmp_path / "board.json"), "--st-echo", runtime=runtime)
    try:
        assert json.loads(sim.say("get board").split(" = ", 1)[1]) == {"oled_addr": 61, "st_echo": True}
        assert json.loads((tmp_path / "settings.json").read_text())["board"] == {"oled_addr": 61, "st_echo": True}
    finally:
        sim.stop()
    r = run_sim(["--state-dir", str(tmp_path), "--board", '{"no_such_pin": 1}'])
    assert r.returncode != 0 and r.stderr.decode().strip() == "sim: --board: unknown board option no_such_pin"
