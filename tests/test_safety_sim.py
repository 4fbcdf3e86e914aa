# Every stop condition on the simulator (a subprocess, over real sockets and
# its console pipe), each with the reason in the log and in /state.
import json
import signal
import time

import pytest

from support.sim_proc import Sim


@pytest.mark.serial("heartbeats 200 ms apart keep a 1 s timeout: parallel tests' load stretches the gaps (conftest.py)")
def test_motor_timeout_and_heartbeat(tmp_path, runtime):
    # 1 s, 5 gaps of 200 ms: a 400 ms timeout (2 gaps) stopped the motors
    # between two heartbeats on a loaded host (a request took the rest).
    sim = Sim(tmp_path, runtime=runtime)
    try:
        assert sim.get("/settings?motor_timeout_ms=1000")[1]["motor_timeout_ms"] == 1000
        sim.get("/motors?a=50&b=-50")
        for _ in range(10):  # heartbeats keep it driving, for 2 s: longer than the timeout
            time.sleep(0.2)
            assert sim.get("/heartbeat")[0] == 200
        assert sim.get("/state")[1]["motors"]["a"] == 50
        sim.wait_for("motors stopped: timeout")  # control lost
        s = sim.get("/state")[1]
        assert (s["motors"], s["last_stop"]) == ({"a": 0, "b": 0, "c": 0, "d": 0}, "timeout")
        # 0 turns it off again: set and hold, as the API reference has it
        sim.get("/settings?motor_timeout_ms=0")
        sim.get("/motor/a/30")
        time.sleep(2)  # twice the timeout it had
        assert sim.get("/state")[1]["motors"]["a"] == 30
    finally:
        sim.stop()


def test_websocket_driver_disconnect(tmp_path, runtime):
    from websockets.sync.client import connect

    sim = Sim(tmp_path, runtime=runtime)
    try:
        with connect("ws://127.0.0.1:%d/ws" % sim.port) as ws:
            ws.send(json.dumps({"cmd": "heartbeat", "timeout_ms": 5000}))
            ws.send(json.dumps({"cmd": "motors", "a": 40, "b": 40}))
            for _ in range(10):
                m = json.loads(ws.recv(5))
                if m.get("cmd") == "motors":
                    break
            assert sim.get("/state")[1]["motors"]["a"] == 40
        sim.wait_for("motors stopped: websocket disconnect")
        assert sim.get("/state")[1]["last_stop"] == "websocket disconnect"
    finally:
        sim.stop()


def test_low_battery_cutoff(tmp_path, runtime):
    sim = Sim(tmp_path, "--motors", "two", "--battery-mv", "9400", runtime=runtime)
    try:
        assert sim.get("/motors?a=60&b=60")[0] == 200  # within the 5 s grace
        sim.wait_for("motors stopped: low battery", timeout=15)
        s = sim.get("/state")[1]
        assert (s["low_battery"], s["last_stop"], s["motors"]) == (True, "low battery", {"a": 0, "b": 0})
        status, body = sim.get("/motor/a/20")
        assert status == 409
        assert body == {"error": "Battery low (9.40 V, cutoff 9.60 V): motors stay off until it reads 9.90 V"}
        assert sim.get("/motor/a/0")[0] == 200  # stopping is always allowed
        assert sim.get("/battery")[1] == {"voltage": "9.40", "voltage_mv": 9400, "percentage": 1}
        assert sim.say("ma 10") == "error: Battery low (9.40 V, cutoff 9.60 V): motors stay off until it reads 9.90 V"
    finally:
        sim.stop()


def test_ctrl_c_and_sigterm_stop_the_motors(tmp_path, runtime):
    for sig, reason in ((signal.SIGINT, "ctrl-c"), (signal.SIGTERM, "terminated")):
        sim = Sim(tmp_path, runtime=runtime)
        sim.get("/motors?a=70")
        log = sim.stop(sig)
        assert "motors stopped: " + reason in log, log
        assert "simulator stopped, motors off" in log


def test_reboot_stops_the_motors(tmp_path, runtime):
    sim = Sim(tmp_path, runtime=runtime)
    try:
        sim.get("/motor/b/-20")
        assert sim.say("reboot") == "rebooting"
        sim.wait_for("motors stopped: reboot")
    finally:
        sim.stop()


def test_boot_button_safe_mode(tmp_path, runtime):
    sim = Sim(tmp_path, "--hold-boot", http=False, runtime=runtime)
    sim.p.wait(20)
    log = sim.stop()
    assert "SAFE MODE: the BOOT button was held at reset." in log
    assert "To start the app again:" in log  # tests/test_sim_traps.py: the command
    assert "HTTP on" not in log


def test_console_settings_on_the_simulator(tmp_path, runtime):
    sim = Sim(tmp_path, runtime=runtime)
    try:
        assert sim.say("set motor_timeout_ms 250") == "settings: motor_timeout_ms = 250"
        assert sim.get("/settings")[1]["motor_timeout_ms"] == 250
        assert sim.say("get ble_disconnect_stop") == "ble_disconnect_stop = 1"
        assert sim.say("set api_token t0ken") == "settings: api_token = ********"
        assert sim.get("/state")[0] == 401
        assert sim.get("/health")[0] == 200
        assert sim.get("/state", {"Authorization": "Bearer t0ken"})[0] == 200
        assert "t0ken" not in sim.log().replace("set api_token t0ken", "")
    finally:
        sim.stop()


def test_issue20_sigterm_under_load_logs_no_traceback(tmp_path, runtime):
    # SIGTERM while 8 clients send requests and a WebSocket drives: five
    # tracebacks (SystemExit inside asyncio callbacks) before.
    import threading
    import urllib.request

    from websockets.sync.client import connect

    for attempt in range(3):
        sim = Sim(tmp_path, runtime=runtime)
        stop = threading.Event()

        def hammer():
            while not stop.is_set():
                try:
                    urllib.request.urlopen("http://127.0.0.1:%d/motors?a=20&b=-20" % sim.port, timeout=2).read()
                except Exception:
                    pass

        with connect("ws://127.0.0.1:%d/ws" % sim.port) as ws:
            ws.send(json.dumps({"cmd": "motors", "c": 30}))
            threads = [threading.Thread(target=hammer) for _ in range(8)]
            for t in threads:
                t.start()
            time.sleep(0.5 + attempt * 0.3)
            log = sim.stop(signal.SIGTERM)
            stop.set()
            for t in threads:
                t.join()
        assert "Traceback" not in log and "Exception in callback" not in log, log
        assert "motors stopped: terminated" in log, log
        assert log.rstrip().endswith("simulator stopped, motors off"), log
