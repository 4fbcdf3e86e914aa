# An external --stbus port that disappears (a USB adapter unplugged; here the
# pty of tools/stbus_sim.py) is reopened by itself when it comes back, with
# one log line each way (issue 20: it stayed at 502 until a reboot).
import os
import subprocess
import sys
import time

import pytest

from support.sim_proc import ROOT, Sim


def _bus(link):
    p = subprocess.Popen([sys.executable, os.path.join(ROOT, "tools", "stbus_sim.py"), "--link", link,
                          "--ids", "1"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert p.stdout.readline().startswith("/dev/")
    return p


def _end(p):
    p.terminate()
    p.wait(5)
    p.stdout.close()


@pytest.mark.cpython_only("--stbus opens a pyserial port; the unix port has no pyserial")
def test_issue20_a_bus_port_that_comes_back_is_reopened(tmp_path, runtime):
    link = str(tmp_path / "stbus")
    bus = _bus(link)
    # 200 ms for a reply, not 50: the virtual bus is a process of its own (a loaded host)
    sim = Sim(tmp_path / "state", "--stbus", link, "--stbus-timeout-ms", "200", "--no-console", runtime=runtime)
    try:
        assert sim.get("/st/1/ping") == (200, {"id": 1, "ok": True, "error": 0})
        _end(bus)  # unplugged
        try:
            statuses = [sim.get("/st/1/ping")[0] for _ in range(5)]
        except OSError:
            raise AssertionError(sim.log())
        assert set(statuses) <= {502, 504} and 502 in statuses, statuses
        bus = _bus(link)  # plugged in again (a new pty behind the same link)
        end = time.time() + 10
        while sim.get("/st/1/ping")[0] != 200:
            assert time.time() < end, sim.log()
            time.sleep(0.2)
        log = sim.log()
        assert log.count("st3215: bus port %s lost" % link) == 1, log
        assert log.count("st3215: bus port %s is back" % link) == 1, log
        assert "Traceback" not in log
    finally:
        sim.stop()
        _end(bus)
