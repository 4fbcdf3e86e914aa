# The official Feetech Python SDK (ftservo-python-sdk, import scservo_sdk) and
# the firmware's own driver against tools/stbus_sim.py over a real pty.
import asyncio
import time

import pytest
import scservo_sdk as scs  # a test dependency: missing means a broken setup, not a skip

pytestmark = pytest.mark.usefixtures("patient_sdk")  # conftest.py


def sdk(link):
    ph = scs.PortHandler(link)
    assert ph.openPort()
    assert ph.setBaudRate(1000000)
    return ph, scs.sms_sts(ph)


def wait_still(pk, ids, limit=30.0):
    # A move takes under a second; the limit only bounds "never": each round
    # reads every id, and on a loaded host 5 s was not enough for 16 servos.
    t0 = time.time()
    while time.time() - t0 < limit:
        # a read that failed (the SDK reports 0 with its error) is no answer
        if all(pk.ReadMoving(i)[:2] == (0, scs.COMM_SUCCESS) for i in ids):
            return
        time.sleep(0.05)
    raise AssertionError("servos still moving")


def test_sdk_ping_read_and_move(stbus):
    ph, pk = sdk(stbus("--ids", "1,2,3"))
    try:
        assert pk.ping(1) == (777, scs.COMM_SUCCESS, 0)  # model number 777 = STS3215
        assert pk.ping(9)[1] == scs.COMM_RX_TIMEOUT
        assert pk.ReadPos(1) == (2048, scs.COMM_SUCCESS, 0)
        assert pk.WritePosEx(1, 1000, 3000, 0) == (scs.COMM_SUCCESS, 0)
        time.sleep(0.05)
        pos, speed, res, err = pk.ReadPosSpeed(1)
        assert res == scs.COMM_SUCCESS and 1000 < pos < 2048 and speed != 0
        wait_still(pk, [1])
        assert pk.ReadPos(1) == (1000, scs.COMM_SUCCESS, 0)
        volt, res, err = pk.read1ByteTxRx(1, scs.SMS_STS_PRESENT_VOLTAGE)
        assert res == scs.COMM_SUCCESS and 100 <= volt <= 126
    finally:
        ph.closePort()


def test_sdk_sync_write_and_sync_read(stbus):
    ph, pk = sdk(stbus("--ids", "1,2,3"))
    try:
        for sid, pos in ((1, 1000), (2, 2500), (3, 3000)):
            assert pk.SyncWritePosEx(sid, pos, 3400, 0)
        assert pk.groupSyncWrite.txPacket() == scs.COMM_SUCCESS
        pk.groupSyncWrite.clearParam()
        wait_still(pk, [1, 2, 3])
        group = scs.GroupSyncRead(pk, scs.SMS_STS_PRESENT_POSITION_L, 4)
        for sid in (1, 2, 3):
            assert group.addParam(sid)
        assert group.txRxPacket() == scs.COMM_SUCCESS
        got = {}
        for sid in (1, 2, 3):
            ok, err = group.isAvailable(sid, scs.SMS_STS_PRESENT_POSITION_L, 2)
            assert ok and err == 0
            got[sid] = group.getData(sid, scs.SMS_STS_PRESENT_POSITION_L, 2)
        assert got == {1: 1000, 2: 2500, 3: 3000}
    finally:
        ph.closePort()


def test_sdk_id_change_sequence(stbus):
    ph, pk = sdk(stbus("--ids", "1,2"))
    try:
        assert pk.unLockEprom(1) == (scs.COMM_SUCCESS, 0)
        assert pk.write1ByteTxRx(1, scs.SMS_STS_ID, 7) == (scs.COMM_SUCCESS, 0)
        assert pk.LockEprom(7) == (scs.COMM_SUCCESS, 0)
        assert pk.ping(7) == (777, scs.COMM_SUCCESS, 0)
        assert pk.ping(1)[1] == scs.COMM_RX_TIMEOUT
        # Locked again: an id write without the unlock does not take.
        assert pk.write1ByteTxRx(7, scs.SMS_STS_ID, 8) == (scs.COMM_SUCCESS, 0)
        assert pk.ping(7)[1] == scs.COMM_SUCCESS and pk.ping(8)[1] == scs.COMM_RX_TIMEOUT
    finally:
        ph.closePort()


def drive(link, coro_fn, echo=False):
    # The firmware's driver through the host serial adapter, as tools/sim.py --stbus does,
    # with 200 ms for a reply rather than its 50: the virtual bus is a process of its own,
    # and on a loaded host both tries of a read missed 50 ms (only absent ids wait it out).
    from esp32motor.st3215.bus import Bus
    from esp32motor.st3215.driver import Driver
    from simulator.serial_stream import open_port

    bus = Bus(open_port(link), echo=echo, timeout_us=200000)
    try:
        return asyncio.run(coro_fn(Driver(bus, log=lambda *a: None)))
    finally:
        bus.close()


def test_firmware_driver_over_the_pty(stbus):
    link = stbus("--ids", "1,2,3")

    async def run(drv):
        found = await drv.scan(1, 5)
        await drv.move_many([(1, 100, 3400, 0), (3, 4000, 3400, 0)])
        await asyncio.sleep(1.5)
        got = await drv.sync_state([1, 2, 3])
        await drv.set_id(2, 12)
        return found, got, await drv.scan(1, 12), drv.stats

    found, got, after, stats = drive(link, run)
    assert found == [1, 2, 3]
    assert [got[i]["position"] for i in (1, 2, 3)] == [100, 2048, 4000]
    assert after == [1, 3, 12]
    assert stats["bad_replies"] == 0


def test_firmware_driver_on_an_echoing_wire(stbus):
    link = stbus("--ids", "4", "--echo")

    async def run(drv):
        return await drv.ping(4), (await drv.state(4))["position"]

    assert drive(link, run, echo=True) == (0, 2048)


def test_faulty_wire_gives_clear_errors_never_wrong_values(stbus):
    from esp32motor.errors import CommandError

    link = stbus("--ids", "1", "--fault-rate", "0.4", "--seed", "3")

    async def run(drv):
        ok = errors = 0
        for i in range(30):
            try:
                d = await drv.state(1)
                assert d["position"] == 2048
                ok += 1
            except CommandError as e:
                assert e.status in (502, 504) and e.message.startswith("ST3215 id 1: ")
                errors += 1
        return ok, errors, drv.stats

    ok, errors, stats = drive(link, run)
    assert ok > 15 and stats["retries"] > 0
