# The firmware's TCP bridge (setting bridge_port) in the simulator: the Feetech
# SDK, unmodified, through a pty made by socat, as a PC user would; the token
# line; one client at a time; the firmware's own servo tasks pause while a
# client is connected and resume after; /state and /health keep answering.
import json
import os
import time

import pytest
import scservo_sdk as scs

from bridge_procs import Procs
from support.bridge_rig import connect, recv_exactly
from support.sim_proc import Sim, free_port
from test_stbus_bridge_sdk import sdk, sync_read, wait_still

pytestmark = pytest.mark.usefixtures("patient_sdk")


@pytest.fixture
def patient_sdk(monkeypatch):
    # conftest's, with 2 s rather than 500 ms: through the simulator on the
    # unix port, on a loaded host, the first request after a pause (HTTP
    # requests, a sleep) was answered after 0.2-1.8 s (CPython: under 0.1 s).
    # Only the absent ids (5 per runtime) wait it out.
    monkeypatch.setattr(scs.port_handler, "LATENCY_TIMER", 2000)


PING1 = bytes([0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB])
ACK1 = bytes([0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC])


@pytest.fixture
def procs(tmp_path):
    p = Procs(tmp_path)
    yield p
    p.close()


@pytest.fixture
def sim(tmp_path, runtime):
    sims = []

    def start(servos="1,2,3", **settings):
        state = tmp_path / ("sim%d" % len(sims))
        os.makedirs(str(state))
        port = free_port()
        settings["bridge_port"] = port
        with open(str(state / "settings.json"), "w") as f:
            json.dump(settings, f)
        s = Sim(state, "--servos", servos, runtime=runtime)
        s.bridge_port = port
        s.wait_for("bridge: TCP bridge on port %d" % port)
        # booted: a client that takes the bus before the boot scan holds the
        # scan, and the console waits for the boot (app.booted) until it leaves
        s.wait_for("st: scan 1-20 found")
        sims.append(s)
        return s

    yield start
    for s in sims:
        s.stop()


def transactions(s, headers=None):
    return s.get("/state", headers)[1]["st"]["errors"]["transactions"]


def wait_log(s, needle, timeout=10):
    return s.wait_for(needle, timeout)


def wait_until(cond, what, timeout=10):
    # A thing that happens every few hundred ms on an idle host: the deadline
    # only bounds "never", for a simulator sharing 2 cores with other tests.
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, what
        time.sleep(0.05)


def test_sdk_through_socat_and_the_firmware_pauses(sim, procs):
    s = sim(",".join(str(i) for i in range(1, 17)))
    ph, pk = sdk(procs.socat(s.bridge_port))
    try:
        wait_log(s, "bridge: servo bus bridged to tcp")
        assert pk.ping(1) == (777, scs.COMM_SUCCESS, 0)
        assert [i for i in range(1, 21) if pk.ping(i)[1] == scs.COMM_SUCCESS] == list(range(1, 17))
        want = {}
        for i in range(1, 17):
            want[i] = 300 + 150 * i
            assert pk.SyncWritePosEx(i, want[i], 3400, 0)
        assert pk.groupSyncWrite.txPacket() == scs.COMM_SUCCESS
        pk.groupSyncWrite.clearParam()
        wait_still(pk, list(want))
        assert sync_read(pk, list(range(1, 7))) == dict((i, want[i]) for i in range(1, 7))
        assert sync_read(pk, list(range(1, 17))) == want
        assert pk.WritePosEx(2, 1000, 3400, 0) == (scs.COMM_SUCCESS, 0)
        wait_still(pk, [2])
        assert pk.ReadPos(2) == (1000, scs.COMM_SUCCESS, 0)
        # the firmware's servo tasks are paused, its HTTP servo commands refused,
        # while /state and /health answer
        n = transactions(s)
        time.sleep(0.8)  # three telemetry periods
        assert transactions(s) == n
        status, body = s.get("/st/1")
        assert status == 409 and body == {
            "error": "ST3215 bus is bridged to a TCP client: the bus belongs to the PC until the bridge ends"}
        assert s.get("/health") == (200, {"healthy": True})
        assert s.get("/state")[1]["st"]["bridge"] == "tcp"
        # an id change, then the firmware sees it when it scans again
        assert pk.unLockEprom(16) == (scs.COMM_SUCCESS, 0)
        assert pk.write1ByteTxRx(16, scs.SMS_STS_ID, 20) == (scs.COMM_SUCCESS, 0)
        assert pk.LockEprom(20) == (scs.COMM_SUCCESS, 0)
        assert pk.ping(20)[1] == scs.COMM_SUCCESS and pk.ping(16)[1] == scs.COMM_RX_TIMEOUT
    finally:
        ph.closePort()
    procs.procs[-1].terminate()  # socat ends (the pty outlives the tool), the TCP client is gone
    wait_log(s, "bridge: tcp bridge ended (host closed); the firmware's servo tasks resume")
    n = transactions(s)
    wait_until(lambda: transactions(s) > n, "telemetry again")
    assert s.get("/state")[1]["st"]["bridge"] is None
    status, body = s.get("/st/scan?from=15&to=20")
    assert status == 200 and body["ids"] == [15, 20], body


def test_token_first_line(sim, procs):
    s = sim(api_token="s3cret")
    c = connect(s.bridge_port)
    c.sendall(b"wrong\n" + PING1)
    assert recv_exactly(c, 200) == b"bridge: wrong or missing token (send it as the first line)\r\n"
    c.close()
    c = connect(s.bridge_port)
    c.sendall(PING1)  # servo bytes without the token line: refused as well
    time.sleep(0.2)
    c.sendall(b"\n")
    assert recv_exactly(c, 200).startswith(b"bridge: wrong or missing token")
    c.close()
    wait_log(s, "bridge: TCP client refused (token)")
    # the README's recipe: socat sends the token line, then the tool's bytes
    ph, pk = sdk(procs.socat(s.bridge_port, "s3cret"))
    try:
        # the session is up before the SDK's first request: its 500 ms wait
        # is not meant to cover the token check and the bus hand-over as well
        wait_log(s, "bridge: servo bus bridged to tcp")
        assert pk.ping(3) == (777, scs.COMM_SUCCESS, 0)
        assert pk.ReadPos(3) == (2048, scs.COMM_SUCCESS, 0)
    finally:
        ph.closePort()
    h = {"Authorization": "Bearer s3cret"}
    assert s.get("/state", h)[1]["st"]["bridge"] in ("tcp", None)


def test_issue20_a_token_change_ends_an_open_session(sim):
    # a session opened under no token, then one under the old token: each
    # ends when api_token changes, with a line that says why
    s = sim()
    a = connect(s.bridge_port)
    a.sendall(PING1)
    assert recv_exactly(a, 6) == ACK1
    s.get("/settings?api_token=t1")
    assert recv_exactly(a, 200) == b"\r\nbridge: API token changed (connect again with the new one)\r\n"
    a.close()
    wait_log(s, "bridge: tcp bridge ended (API token changed)")
    b = connect(s.bridge_port)
    b.sendall(b"t1\n" + PING1)
    assert recv_exactly(b, 6) == ACK1
    s.get("/settings?api_token=t2", {"Authorization": "Bearer t1"})
    assert recv_exactly(b, 200).endswith(b"bridge: API token changed (connect again with the new one)\r\n")
    b.close()


def test_one_client_at_a_time_and_closing_mid_packet(sim):
    s = sim()
    a = connect(s.bridge_port)
    a.sendall(PING1)
    assert recv_exactly(a, 6) == ACK1
    b = connect(s.bridge_port)
    assert recv_exactly(b, 100) == b"bridge: busy, one client at a time\r\n"
    b.close()
    a.sendall(PING1[:3])  # half a packet, then gone
    a.close()
    wait_log(s, "bridge: tcp bridge ended (host closed)")
    time.sleep(0.1)  # longer than a servo waits for the rest of a packet
    c = connect(s.bridge_port)
    c.sendall(PING1)
    assert recv_exactly(c, 6) == ACK1  # the bus resynchronised on the next header
    c.close()
    assert s.get("/health") == (200, {"healthy": True})


def test_usb_bridge_refused_while_a_tcp_client_has_the_bus(sim):
    s = sim()
    a = connect(s.bridge_port)
    a.sendall(PING1)
    assert recv_exactly(a, 6) == ACK1
    assert s.say("bridge usb") == "error: the servo bus is already bridged (tcp)"  # a refusal: no usage
    a.close()
