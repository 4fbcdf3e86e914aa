# `bridge usb` end to end in the simulator: its console on a pty (--console-pty),
# as a board's USB serial port is to a PC. A terminal types the command and
# closes; the Feetech SDK, unmodified, then opens the same port and reaches the
# virtual servos through the firmware's bridge. Meanwhile the motors stopped,
# HTTP refuses servo commands, /state and /health answer.
import time

import pytest
import scservo_sdk as scs
import serial

from support.sim_proc import Sim
from test_stbus_bridge_sdk import sdk, sync_read
from test_st3215_interop import wait_still

pytestmark = pytest.mark.usefixtures("patient_sdk")  # conftest.py

SIXTEEN = list(range(1, 17))


def type_line(link, line, until, timeout=10.0):
    # A terminal program: type a line, read until `until`, close the port.
    with serial.Serial(link, 115200, timeout=0.1) as t:
        t.reset_input_buffer()
        t.write(line + b"\r")
        got = b""
        end = time.monotonic() + timeout
        while until not in got and time.monotonic() < end:
            got += t.read(256)
    return got.decode("utf-8", "replace")


@pytest.mark.cpython_only("--console-pty is made with CPython's pty module; the port's console is stdin")
def test_sdk_through_the_usb_bridge(tmp_path, runtime):
    link = str(tmp_path / "ttySIM")
    s = Sim(tmp_path / "state", "--console-pty", link, "--servos", ",".join(map(str, SIXTEEN)), runtime=runtime)
    try:
        s.wait_for("st: scan 1-20 found")
        assert s.get("/motor/a/60")[0] == 200
        out = type_line(link, b"bridge usb", b"held break")
        assert ("bridge: servo bus on USB at 1000000 baud, motors stopped; the console is gone until a "
                "reset, the BOOT button or a held break") in out, out
        state = s.get("/state")[1]
        assert state["motors"]["a"] == 0 and state["last_stop"] == "bridge usb"
        assert state["st"]["bridge"] == "usb"
        ph, pk = sdk(link)
        try:
            assert pk.ping(1) == (777, scs.COMM_SUCCESS, 0)
            assert [i for i in range(1, 21) if pk.ping(i)[1] == scs.COMM_SUCCESS] == SIXTEEN
            want = {}
            for i in SIXTEEN:
                want[i] = 4000 - 200 * i
                assert pk.SyncWritePosEx(i, want[i], 3400, 0)
            assert pk.groupSyncWrite.txPacket() == scs.COMM_SUCCESS
            pk.groupSyncWrite.clearParam()
            wait_still(pk, SIXTEEN)
            assert sync_read(pk, SIXTEEN[:6]) == dict((i, want[i]) for i in SIXTEEN[:6])
            assert sync_read(pk, SIXTEEN) == want
            # REG_WRITE waits in the servo until ACTION: the firmware never sends either
            assert pk.RegWritePosEx(5, 2500, 3400, 0) == (scs.COMM_SUCCESS, 0)
            assert pk.ReadPos(5) == (want[5], scs.COMM_SUCCESS, 0)
            assert pk.RegAction() == scs.COMM_SUCCESS
            wait_still(pk, [5])
            assert pk.ReadPos(5) == (2500, scs.COMM_SUCCESS, 0)
            status, body = s.get("/st/1")
            assert status == 409 and body == {
                "error": "ST3215 bus is bridged to USB: the bus belongs to the PC until the bridge ends"}
            assert s.get("/health") == (200, {"healthy": True})
        finally:
            ph.closePort()
        # the port outlives the tool, the bridge goes on: a second session works
        ph, pk = sdk(link)
        try:
            assert pk.ReadPos(5) == (2500, scs.COMM_SUCCESS, 0)
        finally:
            ph.closePort()
    finally:
        s.stop()
