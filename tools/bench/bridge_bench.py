# The servo-bus bridge (README "Use the board as a servo adapter"): the Feetech
# SDK's own transactions on the virtual bus (tools/stbus_sim.py, 16 servos)
# directly, through the C bridge (tools/stbus_bridge.py) on its pty and over TCP
# through a socat pty, and through the firmware's Python twin (the simulator's
# bridge_port, socat again). Rows: the time a bridge adds to one read, and the
# SDK's sync-read rate for 6 and 16 servos against the wire's limit at 1 Mbit/s.
# A pty moves bytes at no wire speed, so the wire limit is what a real bus allows.
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

from common import ROOT, Row, free_port

sys.path.insert(0, os.path.join(ROOT, "tools"))
from bridge_procs import Procs  # noqa: E402

SECTION = "bridge"
US_PER_BYTE = 10.0  # 8N1 at 1 Mbit/s
notes = []


def _median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2] if xs else float("nan")


def _measure(link, reads, syncs, where):
    # -> (median seconds per ReadPos, sync-read rate of 6, of 16: one over the
    # median exchange). Medians: a loaded host's stalls do not become the
    # bridge's figure; exchanges that failed (the SDK's own 50 ms timeout) are
    # left out and counted in the notes.
    import scservo_sdk as scs

    ph = scs.PortHandler(link)
    if not ph.openPort() or not ph.setBaudRate(1000000):
        raise RuntimeError("cannot open " + link)
    pk = scs.sms_sts(ph)
    clock = time.perf_counter
    failed = 0
    try:
        for _ in range(5):
            pk.ReadPos(1)  # warm up
        times = []
        for _ in range(reads):
            t0 = clock()
            ok = pk.ReadPos(1)[1] == scs.COMM_SUCCESS
            if ok:
                times.append(clock() - t0)
            failed += not ok
        out = [_median(times)]
        for n in (6, 16):
            g = scs.GroupSyncRead(pk, scs.SMS_STS_PRESENT_POSITION_L, 2)
            for i in range(1, n + 1):
                g.addParam(i)
            times = []
            for _ in range(syncs):
                t0 = clock()
                ok = g.txRxPacket() == scs.COMM_SUCCESS
                if ok:
                    times.append(clock() - t0)
                failed += not ok
            out.append(1.0 / _median(times) if times else None)
    finally:
        ph.closePort()
    if failed:
        notes.append("bridge: %s: %d of %d SDK exchanges failed (left out)" % (where, failed, reads + 2 * syncs))
    return out


def _wire_hz(n):
    return 1e6 / ((8 + n + n * 8) * US_PER_BYTE)  # request, then n replies of 2 data bytes


def run(quick=False):
    if shutil.which("socat") is None:
        raise RuntimeError("socat is not installed")
    # make rebuilds the library when a C source is newer (a stale one would measure old code)
    r = subprocess.run(["make", "--no-print-directory", "-f", "tests/c/c.mk", "c-lib"], cwd=ROOT,
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError("make c-lib failed: " + r.stderr.strip())
    reads, syncs = (20, 10) if quick else (300, 100)
    tmp = tempfile.mkdtemp(prefix="bridge-bench-")
    procs = Procs(tmp)
    ids = ",".join(str(i) for i in range(1, 17))
    res = {}
    try:
        bus = procs.virtual_bus("--ids", ids)
        res["direct"] = _measure(bus, reads, syncs, "direct")

        br = procs.c_bridge(bus)
        bridge = procs.procs[-1]
        res["C bridge, pty"] = _measure(br, reads, syncs, "C bridge, pty")
        bridge.terminate()  # one bridge on the bus at a time
        bridge.wait(5)

        port = procs.c_bridge(bus, tcp=True)
        bridge = procs.procs[-1]
        res["C bridge, TCP via socat"] = _measure(procs.socat(port), reads, syncs, "C bridge, TCP")
        bridge.terminate()
        bridge.wait(5)

        state = os.path.join(tmp, "sim")
        os.makedirs(state)
        port = free_port()
        with open(os.path.join(state, "settings.json"), "w") as f:
            json.dump({"bridge_port": port, "st_telemetry_ms": 0}, f)
        p = procs.popen([sys.executable, os.path.join(ROOT, "tools", "sim.py"), "--state-dir", state,
                         "--http-port", str(free_port()), "--stbus", bus, "--no-console"],
                        stderr=subprocess.DEVNULL)
        for line in p.stdout:
            if "bridge: TCP bridge on port" in line:
                break
        res["Python twin, TCP via socat"] = _measure(procs.socat(port), reads, syncs, "Python twin, TCP")
    finally:
        procs.close()
        shutil.rmtree(tmp, ignore_errors=True)
    direct = res.pop("direct")
    rows = []
    for where, (per, r6, r16) in res.items():
        rows.append(Row(SECTION, "added latency per read, %s" % where, (per - direct[0]) * 1e6, "us",
                        "direct read", direct[0] * 1e6))
    for where, (per, r6, r16) in [("direct", direct)] + list(res.items()):
        rows.append(Row(SECTION, "SDK sync-read 6 servos, %s" % where, r6, "Hz", "wire limit", _wire_hz(6)))
        rows.append(Row(SECTION, "SDK sync-read 16 servos, %s" % where, r16, "Hz", "wire limit", _wire_hz(16)))
    notes.append("bridge: the virtual bus answers over a pty (no wire time), so a rate above what a real bus "
                 "allows is possible; the wire limit is that bound at 1 Mbit/s")
    return rows
