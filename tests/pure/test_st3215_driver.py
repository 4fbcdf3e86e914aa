# The async ST3215 driver and the Python bus twin against the virtual servos
# (tools/stbus_model.py): every operation, timeouts, an absent id, an echoing
# bus and stale replies. Runs on CPython and in the MicroPython VM.
import asyncio
import unittest

from esp32motor.errors import CommandError
from esp32motor.st3215 import api as p
from esp32motor.st3215.bus import Bus
from esp32motor.st3215.driver import Driver
from simulator.stbus_model import VirtualBus, VirtualStream, packet
from helpers import AsyncTestCase


class ManualClock:
    def __init__(self):
        self.now = 0

    def __call__(self):
        return self.now


def rig(ids=(1, 2, 3), echo=False, wire_echo=None, timeout_us=2000, **kw):
    clock = ManualClock()
    vbus = VirtualBus(ids, clock=clock, **kw)
    stream = VirtualStream(vbus, echo=echo if wire_echo is None else wire_echo)
    drv = Driver(Bus(stream, echo=echo, timeout_us=timeout_us), log=lambda *a: None)
    return drv, vbus, stream, clock


def sent(vbus, fn, *args):
    buf = bytearray(p.MAX_PACKET)
    n = fn(buf, *args)
    return bytes(buf[:n])


class DriverTest(AsyncTestCase):
    def setUp(self):
        self.drv, self.vbus, self.stream, self.clock = rig()

    async def expect_error(self, status, coro):
        try:
            await coro
        except CommandError as e:
            self.assertEqual(e.status, status)
            return e.message
        self.fail("no CommandError")

    async def test_ping_present_and_absent(self):
        self.assertEqual(await self.drv.ping(1), 0)
        self.assertEqual(self.vbus.received[-1], sent(self.vbus, p.build_ping, 1))
        msg = await self.expect_error(504, self.drv.ping(9))
        self.assertEqual(msg, "ST3215 id 9: no reply")
        s = self.drv.stats
        self.assertEqual((s["timeouts"], s["retries"], s["bad_replies"]), (2, 1, 0))

    async def test_servo_error_byte_is_reported_raw(self):
        self.vbus.servo(2).error = 0x24
        self.assertEqual(await self.drv.ping(2), 0x24)

    async def test_scan_finds_servos_and_yields_between_ids(self):
        seen = []

        async def other():  # what another front end sees while the scan runs
            for i in range(200):
                seen.append(len(self.vbus.received))
                await asyncio.sleep(0)

        t = asyncio.create_task(other())
        found = await self.drv.scan(1, 20)
        self.assertEqual(found, [1, 2, 3])
        s = self.drv.stats  # the 17 silent ids are answers: a fault-free scan counts no fault
        self.assertEqual((s["timeouts"], s["retries"], s["bad_replies"]), (0, 0, 0))
        end = len(self.vbus.received)
        # it ran before the scan ended (tests/test_st3215_loop.py checks that it
        # runs between every two transactions; the VM's scheduler is not fair)
        self.assertTrue([x for x in seen if x < end], seen)
        self.assertTrue(isinstance(self.drv.scan_ms, int))
        self.assertEqual(self.drv.stats["timeouts"], 0)  # silence is an answer in a scan
        await t

    async def test_full_scan_1_to_253(self):
        drv, vbus, stream, clock = rig(ids=(1, 100, 253), timeout_us=300)
        self.assertEqual(await drv.scan(1, 253), [1, 100, 253])
        self.assertTrue(drv.scan_ms >= 0)
        self.assertEqual(drv.modes, {1: 0, 100: 0, 253: 0})

    async def test_state_and_motion(self):
        d = await self.drv.state(1)
        self.assertEqual((d["position"], d["speed"], d["moving"], d["error"]), (2048, 0, 0, 0))
        self.assertEqual(d["temperature"], 26)
        self.assertTrue(100 <= d["voltage"] <= 126)
        self.assertEqual(d["position_raw"], 2048)
        await self.drv.torque(1, True)
        self.assertEqual(await self.drv.move(1, 3048, 1000, 50), 0)
        self.assertEqual(self.vbus.received[-1], sent(self.vbus, p.build_move, 1, 3048, 1000, 50))
        self.clock.now += 300
        d = await self.drv.state(1)
        self.assertEqual(d["moving"], 1)
        self.assertTrue(2048 < d["position"] < 3048, d)
        self.assertTrue(0 < d["speed"] <= 1000, d)
        self.assertTrue(d["load"] > 0 and d["current"] > 0, d)
        self.clock.now += 3000
        d = await self.drv.state(1)
        self.assertEqual((d["position"], d["speed"], d["moving"]), (3048, 0, 0))

    async def test_speed_and_acceleration_shape_the_move(self):
        await self.drv.move(1, 4000, 500, 0)
        await self.drv.move(2, 4000, 2000, 0)
        await self.drv.move(3, 4000, 2000, 5)  # 500 steps/s^2: still ramping up
        self.clock.now += 500
        p1 = (await self.drv.state(1))["position"]
        p2 = (await self.drv.state(2))["position"]
        p3 = (await self.drv.state(3))["position"]
        self.assertTrue(abs(p1 - (2048 + 250)) <= 5, p1)
        self.assertTrue(abs(p2 - (2048 + 1000)) <= 5, p2)
        self.assertTrue(abs(p3 - (2048 + 62)) <= 10, p3)

    async def test_move_many_is_one_sync_write(self):
        before = len(self.vbus.received)
        await self.drv.move_many([(1, 1000, 500, 20), (2, 2048, 1000, 50), (3, 3000, 1500, 100)])
        self.assertEqual(len(self.vbus.received), before + 1)
        want = "FF FF FE 1C 83 29 07 01 14 E8 03 00 00 F4 01 02 32 00 08 00 00 E8 03 03 64 B8 0B 00 00 DC 05 0B"
        self.assertEqual(self.vbus.received[-1], bytes(int(x, 16) for x in want.split()))
        self.clock.now += 5000
        got = await self.drv.sync_state([1, 2, 3])
        self.assertEqual([got[i]["position"] for i in (1, 2, 3)], [1000, 2048, 3000])

    async def test_torque_one_and_all(self):
        await self.drv.torque(3, True)
        self.assertTrue(self.vbus.servo(3).torque())
        await self.drv.torque(3, False)
        self.assertFalse(self.vbus.servo(3).torque())
        before = len(self.vbus.received)
        await self.drv.torque_many([1, 2, 3], True)
        self.assertEqual(len(self.vbus.received), before + 1)
        self.assertEqual(self.vbus.received[-1][4], p.SYNC_WRITE)
        self.assertEqual([self.vbus.servo(i).torque() for i in (1, 2, 3)], [True, True, True])

    async def test_set_id(self):
        before = len(self.vbus.received)
        await self.drv.set_id(1, 7)
        self.assertEqual(sorted(self.vbus.servos), [2, 3, 7])
        self.assertEqual(self.vbus.servo(7).t[p.LOCK], 1)  # locked again
        seq = self.vbus.received[before:]
        want = ["FF FF 01 04 03 37 00 C0", "FF FF 01 04 03 05 07 EB", "FF FF 07 04 03 37 01 B9"]
        wanted = [bytes(int(x, 16) for x in w.split()) for w in want]
        # ping new (silent), ping old, the official sequence, ping new
        self.assertEqual(seq[-4:-1], wanted)
        self.assertEqual(seq[-1], sent(self.vbus, p.build_ping, 7))
        self.assertEqual(await self.drv.ping(7), 0)

    async def test_set_id_refuses_a_taken_id_and_a_missing_servo(self):
        before = len(self.vbus.received)
        msg = await self.expect_error(409, self.drv.set_id(1, 2))
        self.assertEqual(msg, "ST3215 id 2 is already in use")
        self.assertEqual([pk[4] for pk in self.vbus.received[before:]], [p.PING])  # nothing written
        await self.expect_error(504, self.drv.set_id(9, 10))
        self.assertEqual(sorted(self.vbus.servos), [1, 2, 3])

    async def test_eeprom_needs_the_unlock(self):
        # Written without the unlock, the id stays: the model honours the lock.
        n = p.build_write_u8(self.drv.tx, 1, p.ID, 9)
        async with self.drv.lock:
            await self.drv.request(1, n)
        self.assertEqual(sorted(self.vbus.servos), [1, 2, 3])

    async def test_mode_and_calibration(self):
        await self.drv.set_mode(2, p.MODE_WHEEL)
        s = self.vbus.servo(2)
        self.assertEqual((s.mode(), s.t[p.LOCK]), (1, 1))
        await self.drv.set_mode(2, p.MODE_SERVO)
        self.assertEqual(s.mode(), 0)
        await self.drv.move(1, 1000, 0, 0)
        self.clock.now += 2000
        self.assertEqual((await self.drv.state(1))["position"], 1000)
        await self.drv.calibrate(1)
        d = await self.drv.state(1)
        self.assertEqual(d["position"], 2048)
        err, raw = await self.drv.read(1, p.OFFSET, 2)
        self.assertEqual(p.sm_decode(p.get_u16(raw, 0), 11), 1000 - 2048)

    async def test_wheel_mode_turns(self):
        await self.drv.set_mode(1, p.MODE_WHEEL)
        await self.drv.move(1, 0, -1000, 0)  # the sign of the speed is the direction
        self.clock.now += 1000
        d = await self.drv.state(1)
        self.assertEqual((d["speed"], d["moving"], d["position"]), (-1000, 1, 1048))

    async def test_sync_state_skips_a_silent_servo(self):
        del self.vbus.servos[2]
        got = await self.drv.sync_state([1, 2, 3])
        self.assertEqual(got[2], None)
        self.assertEqual((got[1]["position"], got[3]["position"]), (2048, 2048))
        self.assertEqual(self.drv.stats["timeouts"], 1)

    async def test_a_packet_that_cannot_be_built_is_never_sent(self):
        before = len(self.vbus.received)
        for bad in (0, 400):
            try:
                await self.drv.read(1, 56, bad)
                self.fail("read %d bytes" % bad)
            except CommandError as e:
                self.assertEqual(e.message, "ST3215 read of 1-330 bytes only")
        for coro in (self.drv.ping(255), self.drv.move_many([(1, 0, 0, 0)] * 40),
                     self.drv.sync_state([254]), self.drv.torque_many([], True)):
            try:
                await coro
                self.fail("sent")
            except CommandError as e:
                self.assertTrue(e.message.startswith("ST3215 packet not built"), e.message)
        self.assertEqual((len(self.vbus.received), self.stream.writes), (before, 0))

    async def test_many_callers_never_interleave(self):
        jobs = []
        for i in range(10):
            jobs.append(self.drv.ping(1 + i % 3))
            jobs.append(self.drv.state(1 + i % 3))
            jobs.append(self.drv.move(1 + i % 3, 100 * i, 500, 10))
            jobs.append(self.drv.sync_state([1, 2, 3]))
        await asyncio.gather(*jobs)
        s = self.drv.stats
        self.assertEqual((s["timeouts"], s["bad_replies"], s["retries"]), (0, 0, 0))


class LazyLoadTest(AsyncTestCase):
    def forget(self, names):
        # Drops the modules so an import would register them again; returns
        # what to put back.
        import sys

        import esp32motor.st3215 as pkg

        old = {}
        for name in names:
            mod = sys.modules.pop("esp32motor.st3215." + name, None)
            if mod is not None:
                old[name] = mod
                delattr(pkg, name)
        return old

    def restore(self, old):
        import sys

        import esp32motor.st3215 as pkg

        for name, mod in old.items():
            sys.modules["esp32motor.st3215." + name] = mod
            setattr(pkg, name, mod)

    def loaded(self, name):
        import sys

        return "esp32motor.st3215." + name in sys.modules

    async def test_scan_and_telemetry_load_no_operations(self):
        # The running app's boot scan and telemetry use driver.py and
        # protocol.py only; the everyday operations (ops.py) load with the
        # first such verb, the setup ones (admin.py) with each of theirs,
        # and the public API (api.py) never loads on the firmware.
        old = self.forget(("ops", "admin", "api"))  # as a fresh boot: no verb has run yet
        try:
            drv, vbus, stream, clock = rig()
            self.assertEqual(await drv.scan(1, 5), [1, 2, 3])
            self.assertEqual(drv.modes, {1: 0, 2: 0, 3: 0})
            self.assertEqual(sorted(await drv.sync_state([1, 2, 3])), [1, 2, 3])
            self.assertEqual([self.loaded(m) for m in ("ops", "admin", "api")], [False, False, False])
            self.assertEqual(await drv.ping(1), 0)
            self.assertEqual((await drv.state(2))["position"], 2048)
            self.assertEqual(await drv.move(1, 1000, 0, 0), 0)
            await drv.move_many([(2, 1000, 0, 0), (3, 1000, 0, 0)])
            await drv.torque_many([1, 2, 3], True)
            self.assertEqual(await drv.mode(1), 0)  # from the scan's cache
            self.assertEqual([self.loaded(m) for m in ("ops", "admin", "api")], [True, False, False])
            # the setup ones are cold: released after each call, loaded again by the next
            await drv.set_mode(2, 0)
            self.assertEqual([self.loaded(m) for m in ("ops", "admin", "api")], [True, False, False])
            self.assertEqual((await drv.read(2, 33, 1))[1], b"\x00")
            self.assertEqual([self.loaded(m) for m in ("ops", "admin", "api")], [True, False, False])
        finally:
            self.restore(old)


class WireTest(AsyncTestCase):
    async def test_half_duplex_echo_is_dropped(self):
        drv, vbus, stream, clock = rig(echo=True)
        self.assertEqual(await drv.ping(1), 0)
        self.assertEqual((await drv.state(2))["position"], 2048)
        await drv.move_many([(1, 100, 0, 0), (3, 200, 0, 0)])
        clock.now += 3000
        got = await drv.sync_state([1, 3])
        self.assertEqual((got[1]["position"], got[3]["position"]), (100, 200))
        self.assertEqual(stream.any(), 0)
        self.assertEqual(drv.stats["bad_replies"], 0)

    async def test_stale_bytes_waiting_are_flushed(self):
        drv, vbus, stream, clock = rig()
        stream.inject(packet(1, 0, b"\xe8\x03"))  # an old position reply: 1000
        self.assertEqual((await drv.read(1, p.PRESENT_POSITION, 2))[1], b"\x00\x08")
        self.assertEqual(drv.stats["retries"], 0)

    async def test_late_reply_after_the_flush_is_never_the_answer(self):
        drv, vbus, stream, clock = rig()
        stream.inject_on_write(packet(1, 0))  # the ack of an earlier write, arriving late
        d = await drv.state(1)
        self.assertEqual(d["position"], 2048)
        self.assertEqual((drv.stats["bad_replies"], drv.stats["retries"]), (1, 1))
        stream.inject_on_write(packet(2, 0, bytes(15)))  # the right shape, but from id 2
        self.assertEqual((await drv.state(1))["position"], 2048)

    async def test_garbage_then_reply_resynchronises(self):
        drv, vbus, stream, clock = rig()
        # Noise ahead of the answer uses up the bytes the read waits for; the
        # retry (after the line went quiet) gets the clean answer.
        stream.inject_on_write(b"\x00\xff")
        self.assertEqual(await drv.ping(1), 0)
        self.assertEqual((drv.stats["bad_replies"], drv.stats["retries"]), (1, 1))

    async def test_every_reply_broken_is_a_clear_error(self):
        drv, vbus, stream, clock = rig(fault_rate=1.0, seed=7)
        statuses = set()
        for sid in (1, 2, 3, 1, 2, 3):
            try:
                await drv.state(sid)
                self.fail("a broken reply was accepted")
            except CommandError as e:
                statuses.add(e.status)
                self.assertTrue(e.message.startswith("ST3215 id %d: " % sid), e.message)
        self.assertTrue(statuses <= {502, 504})
        s = drv.stats
        self.assertEqual(s["timeouts"] + s["bad_replies"], 12)
        self.assertEqual(s["retries"], 6)

    async def test_faulty_wire_never_yields_a_wrong_value(self):
        drv, vbus, stream, clock = rig(fault_rate=0.3, seed=11)
        ok = 0
        for i in range(60):
            sid = 1 + i % 3
            vbus.servo(sid).pos = float(100 + 37 * i)
            try:
                d = await drv.state(sid)
            except CommandError as e:
                self.assertTrue(e.status in (502, 504))
                continue
            self.assertEqual(d["position"], 100 + 37 * i)
            ok += 1
        self.assertTrue(ok > 40, ok)  # the retry rescues most
        self.assertTrue(drv.stats["retries"] > 0)

    async def test_closed_bus_is_an_error(self):
        drv, vbus, stream, clock = rig()
        drv.bus.close()
        try:
            await drv.ping(1)
            self.fail("closed bus answered")
        except CommandError as e:
            self.assertEqual(e.status, 502)


class BusTwinTest(unittest.TestCase):
    def test_api_matches_the_c_module(self):
        stream = VirtualStream(VirtualBus((1,)))
        bus = Bus(stream, echo=False, timeout_us=3000)
        rx = bytearray(16)
        tx = bytearray(p.MAX_PACKET)
        n = p.build_ping(tx, 1)
        self.assertEqual(bus.transact(tx[:n], rx, 6), 6)
        self.assertEqual(bytes(rx[:6]), b"\xff\xff\x01\x02\x00\xfc")
        self.assertEqual(bus.transact(tx[:n], rx, 0), 0)
        with self.assertRaises(ValueError):
            bus.transact(tx[:n], rx, 17)
        bus.set_timeout(100)
        self.assertEqual(bus.timeout_us, 100)
        with self.assertRaises(ValueError):
            bus.set_timeout(-1)
        bus.timeout_us = 200
        self.assertEqual(bus.timeout_us, 200)
        with self.assertRaises(ValueError):
            bus.timeout_us = 60000001
        self.assertEqual(bus.write(tx[:n]), None)
        self.assertEqual(bus.transact(b"", rx, 6), 0)  # the ping's answer was flushed
        bus.echo = True
        self.assertEqual(bus.transact(tx[:n], rx, 6), 0)  # echo expected, none came
        bus.close()
        with self.assertRaises(OSError):
            bus.write(tx[:n])

    def test_an_echo_that_is_not_the_request_means_no_reply(self):
        # A late echo of the previous request (a slow host adapter) comes first:
        # reading on would take this request's own echo as the reply.
        tx = bytearray(p.MAX_PACKET)
        n = p.build_ping(tx, 2)
        late = bytes(tx[:n])
        n = p.build_ping(tx, 1)

        class Wire:
            inbox = b""

            def write(self, buf):
                self.inbox += late + bytes(buf)

            def any(self):
                return len(self.inbox)

            def readinto(self, buf):
                k = min(len(buf), len(self.inbox))
                buf[:k] = self.inbox[:k]
                self.inbox = self.inbox[k:]
                return k

        bus = Bus(Wire(), echo=True, timeout_us=3000)
        rx = bytearray(16)
        self.assertEqual(bus.transact(tx[:n], rx, 6), 0)
        bus.echo = False
        self.assertEqual(bus.transact(tx[:n], rx, 6), 6)  # the same wire, read as it is
        self.assertEqual(bytes(rx[:6]), late)

    def test_absent_servo_times_out_within_the_bound(self):
        from esp32motor.st3215.bus import ticks_diff, ticks_us

        bus = Bus(VirtualStream(VirtualBus((1,))), timeout_us=5000)
        tx = bytearray(8)
        n = p.build_ping(tx, 2)
        t0 = ticks_us()
        self.assertEqual(bus.transact(tx[:n], bytearray(6), 6), 0)
        took = ticks_diff(ticks_us(), t0)
        self.assertTrue(5000 <= took < 100000, took)
