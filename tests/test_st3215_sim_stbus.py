# tools/sim.py --stbus PORT: the simulator drives servos behind a serial port
# (here tools/stbus_sim.py's pty, as it would a USB bus-servo adapter) with the
# firmware's own driver, reachable over the REST API on loopback.
import time

import pytest

from support.http_sim import Sim


@pytest.mark.cpython_only("--stbus opens a pyserial port; the unix port has no pyserial")
def test_simulator_on_a_serial_bus(tmp_path, stbus, runtime):
    link = stbus("--ids", "4,6")
    # 200 ms for a reply, not 50: the virtual bus is a process of its own (a loaded host)
    sim = Sim(tmp_path / "state", "--stbus", link, "--stbus-timeout-ms", "200", runtime=runtime)
    try:
        sim.wait_for("st3215: Python bus")
        sim.wait_for("st: scan 1-20 found [4, 6]")
        assert sim.json("/st") == {"ids": [4, 6]}
        assert sim.json("/st/4/pos/1000?speed=3400&acc=0")["position"] == 1000
        end = time.monotonic() + 10
        while time.monotonic() < end:
            d = sim.json("/st/4")
            if d["position"] == 1000 and not d["moving"]:
                break
            time.sleep(0.1)
        assert (d["position"], d["moving"]) == (1000, 0)
        st = sim.json("/state")["st"]
        assert st["bus"] == "python" and sorted(st["telemetry"]) == ["4", "6"]
        assert sim.json("/st/9/ping", 504)["error"] == "ST3215 id 9: no reply"
    finally:
        sim.stop()
