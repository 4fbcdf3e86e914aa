# Nothing blocks the event loop longer than a bounded slice (issue 20): on a
# pty bus (tools/stbus_sim.py) with absent ids, scans run back to back while
# the motor timeout (300 ms) must fire on time and /health must stay quick.
# Behaviour bounds from the issue, asserted: every stop observed <= 350 ms
# after the last command over 20 runs, /health p99 < 50 ms during the scans.
# A shared 2-core host can deschedule the simulator for tens of ms, so the
# 20-run measurement is made up to five times and one must meet the bounds
# (three missed them all once, beside other sessions' load: p99 70-98 ms);
# a loop held by bus I/O misses them every time (358-567 ms, p99 ~190 ms).
# A stop before 290 ms (counted from before the command was sent) is a
# fault in any attempt.
import json
import threading
import time
import urllib.request

import pytest

from support.sim_proc import Sim


def _get(port, path, timeout=5):
    with urllib.request.urlopen("http://127.0.0.1:%d%s" % (port, path), timeout=timeout) as r:
        return r.read()


def _measure(port):
    # Two scans back to back, a /health prober, 20 motor-timeout stops timed.
    done = threading.Event()
    scans = []

    def scanner():
        while not done.is_set():
            _get(port, "/st/scan?from=1&to=60", timeout=60)
            scans.append(1)

    health = []

    def prober():
        while not done.is_set():
            t = time.monotonic()
            _get(port, "/health")
            health.append(time.monotonic() - t)
            time.sleep(0.02)

    threads = [threading.Thread(target=scanner) for _ in range(2)] + [threading.Thread(target=prober)]
    for t in threads:
        t.start()
    time.sleep(0.5)  # both scans under way
    stops, early = [], []
    try:
        for _ in range(20):
            sent = time.monotonic()  # the command is taken after this ...
            _get(port, "/motors?a=50")
            t0 = time.monotonic()  # ... and before this
            while json.loads(_get(port, "/state"))["motors"]["a"] != 0:
                time.sleep(0.005)
                assert time.monotonic() - t0 < 5, "the timeout never fired"
            now = time.monotonic()
            early.append((now - sent) * 1000)  # at least the timeout, however slow the answer
            stops.append((now - t0) * 1000)
    finally:
        done.set()
        for t in threads:
            t.join(120)
    health.sort()
    p99 = health[int(len(health) * 0.99) - 1] * 1000
    print("stop after %s ms; /health p99 %.1f ms over %d probes, %d scans"
          % ([round(x) for x in stops], p99, len(health), len(scans)))
    return stops, early, p99


@pytest.mark.cpython_only("--stbus opens a pyserial port; the unix port has no pyserial")
@pytest.mark.serial("its bounds are milliseconds of latency: parallel tests' load breaks them (conftest.py)")
def test_issue20_motor_timeout_and_health_during_scans(tmp_path, stbus, runtime):
    link = stbus("--ids", "1,2")  # 3..60 are absent: every one a full bus timeout
    sim = Sim(tmp_path, "--stbus", link, "--no-console", runtime=runtime)
    try:
        port = sim.port
        _get(port, "/settings?motor_timeout_ms=300")
        results = []
        for _ in range(5):
            stops, early, p99 = _measure(port)
            # never early: counted from before the command was sent (a stop
            # counted from its answer read 276 ms when the answer was slow)
            assert min(early) >= 290, early
            results.append((stops, p99))
            if max(stops) <= 350 and p99 < 50:
                break
        else:
            raise AssertionError("bounds missed in every attempt: %s" % results)
        assert "motors stopped: timeout" in sim.log()
    finally:
        sim.stop()
