# The official Feetech SDK (scservo_sdk), unmodified, through the C bridge
# (tools/stbus_bridge.py: stbus_bridge.c on the POSIX back end) to the virtual
# servo bus (tools/stbus_sim.py): on the bridge's pty (the "USB" side) and over
# TCP through a pty made by socat, as a PC user would.
import os
import time

import pytest
import scservo_sdk as scs

from bridge_procs import Procs
from support.bridge_rig import connect, recv_exactly
from test_st3215_interop import wait_still
from test_stbus_core_c import make

pytestmark = pytest.mark.usefixtures("patient_sdk")  # conftest.py

SIX = list(range(1, 7))
SIXTEEN = list(range(1, 17))


@pytest.fixture(scope="module", autouse=True)
def c_lib():
    r = make("c-lib")
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.fixture
def procs(tmp_path):
    p = Procs(tmp_path)
    yield p
    p.close()


@pytest.fixture(params=["pty", "tcp"])
def via(request, stbus, procs, tmp_path):
    # via(ids) -> (the port a PC tool opens, the file the bus records its bytes in)
    def start(ids):
        record = str(tmp_path / "bus.bin")
        bus = stbus("--ids", ",".join(map(str, ids)), "--record", record)
        if request.param == "pty":
            return procs.c_bridge(bus), record
        return procs.socat(procs.c_bridge(bus, tcp=True)), record

    return start


def sdk(link):
    ph = scs.PortHandler(link)
    assert ph.openPort()
    assert ph.setBaudRate(1000000)
    return ph, scs.sms_sts(ph)


def sync_read(pk, ids, addr=scs.SMS_STS_PRESENT_POSITION_L, n=2):
    g = scs.GroupSyncRead(pk, addr, n)
    for i in ids:
        assert g.addParam(i)
    assert g.txRxPacket() == scs.COMM_SUCCESS
    out = {}
    for i in ids:
        ok, err = g.isAvailable(i, addr, n)
        assert ok and err == 0, i
        out[i] = g.getData(i, addr, n)
    return out


def test_ping_scan_read_write(via):
    link, _ = via(SIX)
    ph, pk = sdk(link)
    try:
        assert pk.ping(1) == (777, scs.COMM_SUCCESS, 0)
        found = [i for i in range(1, 21) if pk.ping(i)[1] == scs.COMM_SUCCESS]
        assert found == SIX
        assert pk.ReadPos(3) == (2048, scs.COMM_SUCCESS, 0)
        assert pk.WritePosEx(3, 1000, 3400, 0) == (scs.COMM_SUCCESS, 0)
        wait_still(pk, [3])
        assert pk.ReadPos(3) == (1000, scs.COMM_SUCCESS, 0)
    finally:
        ph.closePort()


@pytest.mark.parametrize("ids", [SIX, SIXTEEN], ids=["6", "16"])
def test_sync_write_and_sync_read(via, ids):
    link, _ = via(ids)
    ph, pk = sdk(link)
    try:
        want = {}
        for i in ids:
            want[i] = 500 + 200 * i
            assert pk.SyncWritePosEx(i, want[i], 3400, 0)
        assert pk.groupSyncWrite.txPacket() == scs.COMM_SUCCESS
        pk.groupSyncWrite.clearParam()
        wait_still(pk, ids)
        for _ in range(5):  # repeated: every reply burst of 6 or 16 comes through whole
            assert sync_read(pk, ids) == want
        block = sync_read(pk, ids, scs.SMS_STS_PRESENT_POSITION_L, 8)  # position..voltage
        assert sorted(block) == ids
    finally:
        ph.closePort()


def test_id_change(via):
    link, _ = via([1, 2])
    ph, pk = sdk(link)
    try:
        assert pk.unLockEprom(1) == (scs.COMM_SUCCESS, 0)
        assert pk.write1ByteTxRx(1, scs.SMS_STS_ID, 9) == (scs.COMM_SUCCESS, 0)
        assert pk.LockEprom(9) == (scs.COMM_SUCCESS, 0)
        assert pk.ping(9) == (777, scs.COMM_SUCCESS, 0)
        assert pk.ping(1)[1] == scs.COMM_RX_TIMEOUT
    finally:
        ph.closePort()


def test_packets_the_firmware_never_builds_pass_byte_for_byte(via):
    link, record = via([1, 2])
    ph, pk = sdk(link)
    try:
        # REG_WRITE waits in the servo until ACTION; a RESET to an absent id
        # is answered by nobody but still reaches the wire.
        assert pk.RegWritePosEx(2, 3000, 3400, 0) == (scs.COMM_SUCCESS, 0)
        time.sleep(0.2)
        assert pk.ReadPos(2) == (2048, scs.COMM_SUCCESS, 0)
        assert pk.RegAction() == scs.COMM_SUCCESS
        wait_still(pk, [2])
        assert pk.ReadPos(2) == (3000, scs.COMM_SUCCESS, 0)
        reset = bytes([0xFF, 0xFF, 0x30, 0x02, 0x06, (~(0x30 + 0x02 + 0x06)) & 0xFF])
        ph.clearPort()
        assert ph.writePort(list(reset)) == len(reset)
        time.sleep(0.2)
    finally:
        ph.closePort()
    wire = open(record, "rb").read()
    reg = bytes([0xFF, 0xFF, 2, 10, 4, 41, 0, 3000 & 0xFF, 3000 >> 8, 0, 0, 3400 & 0xFF, 3400 >> 8])
    reg += bytes([(~sum(reg[2:])) & 0xFF])
    action = bytes([0xFF, 0xFF, 0xFE, 2, 5, (~(0xFE + 2 + 5)) & 0xFF])
    i = wire.find(reg)
    assert i >= 0 and wire.find(action, i) > i and wire.endswith(reset)


def test_bus_garbage_reaches_the_host_unchanged(stbus, procs, tmp_path):
    # A corrupting wire (the virtual bus drops or flips a bit in 40 % of the
    # replies): the bridge passes the bytes as they are, so the SDK sees the
    # same failures it would on a direct adapter, and never a wrong value.
    bus = stbus("--ids", "1", "--fault-rate", "0.4", "--seed", "5")
    ph, pk = sdk(procs.c_bridge(bus))
    try:
        results = []
        for _ in range(40):
            pos, res, err = pk.ReadPos(1)
            results.append(res)
            assert res != scs.COMM_SUCCESS or pos == 2048
        assert results.count(scs.COMM_SUCCESS) >= 10
        assert set(results) - {scs.COMM_SUCCESS}  # the faults came through
        assert pk.ping(1)[1] in (scs.COMM_SUCCESS, scs.COMM_RX_TIMEOUT, scs.COMM_RX_CORRUPT)
    finally:
        ph.closePort()


def test_raw_noise_both_ways(procs, tmp_path):
    # Not a servo bus: a pty the test drives. Every byte value passes both ways.
    import tty

    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    try:
        port = procs.c_bridge(os.ttyname(slave), True)
        s = connect(port)
        noise = bytes(range(256)) * 4
        s.sendall(noise)
        got = b""
        deadline = time.monotonic() + 3
        while len(got) < len(noise) and time.monotonic() < deadline:
            got += os.read(master, 4096)
        assert got == noise
        os.write(master, noise[::-1])
        assert recv_exactly(s, len(noise)) == noise[::-1]
        s.close()
    finally:
        os.close(master)
        os.close(slave)


def test_tcp_client_closing_mid_packet_then_the_next_client(stbus, procs):
    port = procs.c_bridge(stbus("--ids", "1"), tcp=True)
    s = connect(port)
    s.sendall(bytes([0xFF, 0xFF, 0x01, 0x04, 0x02]))  # half a READ
    s.close()
    time.sleep(0.2)
    ping = bytes([0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB])
    # Until the bridge has seen the hang-up (it looks every 50 ms, later on a
    # loaded host) the next client is refused as busy, or reset with its ping
    # unread: those are retried, within a deadline that only bounds a bridge
    # that never takes a client again.
    end = time.monotonic() + 15
    while True:
        s = connect(port)
        try:
            s.sendall(ping)
            reply = recv_exactly(s, 6, 2.0)
        except OSError:
            reply = b""
        s.close()
        if reply not in (b"", b"bridge") or time.monotonic() > end:  # b"bridge": busy, one client...
            break
        time.sleep(0.1)
    # the bus threw the torn packet away and resynchronised on the next header
    assert reply == bytes([0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC])


def test_second_tcp_client_is_refused(stbus, procs):
    port = procs.c_bridge(stbus("--ids", "1"), tcp=True)
    a = connect(port)
    time.sleep(0.1)
    b = connect(port)
    assert recv_exactly(b, 100) == b"bridge: busy, one client at a time\r\n"
    b.close()
    a.sendall(bytes([0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB]))
    assert recv_exactly(a, 6) == bytes([0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC])  # the first one keeps the bus
    a.close()
