# Bus faults: one reply in ten dropped or corrupted, by tools/stbus_sim.py
# --fault-rate 0.1 behind a pty and by the simulator's in-process servos
# (--fault-rate 0.1). The driver retries, telemetry keeps coming, failures
# are the documented 502/504 errors, and the counters are in /state.
import time

import pytest

from support.sim_proc import Sim

READS = 60
# The virtual bus is a process of its own: on a loaded host it answered later
# than 50 ms often enough to fail reads the faults had spared (53 of 60 ok).
SLOW_HOST_MS = "200"


def _reads(sim):
    ok = failed = 0
    for i in range(READS):
        status, body = sim.get("/st/%d" % (1 + i % 3))
        if status == 200:
            assert 0 <= body["position"] <= 4095 and body["error"] == 0, body
            ok += 1
        else:
            assert status in (502, 504) and body["error"].startswith("ST3215 id "), (status, body)
            failed += 1
    return ok, failed


def _telemetry_keeps_coming(sim):
    first = sim.get("/state")[1]["st"]
    time.sleep(2.5)
    later = sim.get("/state")[1]["st"]
    assert sorted(later["telemetry"]) == ["1", "2", "3"], later
    errors = later["errors"]
    assert later["errors"]["transactions"] > first["errors"]["transactions"]  # still polling
    return errors


def _check(sim, label):
    ok, failed = _reads(sim)
    errors = _telemetry_keeps_coming(sim)
    # With one retry a read fails only when both tries do (about 1 %).
    assert ok >= READS - 6, (ok, failed)
    assert errors["retries"] > 0 and errors["timeouts"] + errors["bad_replies"] > 0, errors
    print("%s: %d/%d reads ok, %d failed cleanly; /state errors %s" % (label, ok, READS, failed, errors))


def test_in_process_fault_rate(tmp_path, runtime):
    sim = Sim(tmp_path, "--fault-rate", "0.1", runtime=runtime)
    try:
        sim.wait_for("st: scan 1-20 found")
        _check(sim, "in-process bus, fault rate 0.1")
    finally:
        sim.stop()


@pytest.mark.cpython_only("--stbus opens a pyserial port; the unix port has no pyserial")
def test_stbus_sim_fault_rate(tmp_path, stbus, runtime):
    link = stbus("--ids", "1,2,3", "--fault-rate", "0.1")
    sim = Sim(tmp_path / "state", "--stbus", link, "--stbus-timeout-ms", SLOW_HOST_MS, runtime=runtime)
    try:
        sim.wait_for("st: scan 1-20 found")
        ids = sim.get("/st")[1]["ids"]
        if ids != [1, 2, 3]:  # a boot scan can miss an id when both tries fail
            ids = sim.get("/st/scan")[1]["ids"]
        assert ids == [1, 2, 3], ids
        _check(sim, "tools/stbus_sim.py --fault-rate 0.1")
    finally:
        sim.stop()
