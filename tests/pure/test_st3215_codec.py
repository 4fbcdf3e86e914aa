# The firmware's C codec (stbus.codec, firmware/cmodules/stbus/stbus_codec.c)
# against the Python codec, function by function, on the inputs the driver
# gives and on pseudo-random ones; and the driver on it over the virtual
# servos. Runs where the C module is importable (a MicroPython built with it,
# e.g. the unix port with USER_C_MODULES); skipped elsewhere (the host's
# parity with the gcc-built core is tests/test_st3215_codec_parity.py).
import unittest

from esp32motor.st3215 import api as p
from simulator.stbus_model import VirtualBus, VirtualStream, packet
from helpers import AsyncTestCase

try:
    from stbus import codec as C
except ImportError:
    C = None


class Rng:
    # a small LCG: the same inputs on every runtime
    def __init__(self, seed=7):
        self.x = seed

    def __call__(self, lo, hi):
        self.x = (self.x * 1103515245 + 12345) & 0x7FFFFFFF
        return lo + (self.x >> 8) % (hi - lo + 1)


def both(name, *args, cap=p.MAX_PACKET):
    out = []
    for codec in (p, C):
        buf = bytearray(cap)
        r = getattr(codec, name)(buf, *args)
        out.append((r, bytes(buf[:r]) if r > 0 else None))
    return out


@unittest.skipIf(C is None, "no stbus C module in this runtime")
class CodecParityTest(unittest.TestCase):
    def test_builders(self):
        r = Rng()
        for _ in range(400):
            sid, addr, n, v = r(-1, 256), r(0, 255), r(0, 255), r(0, 255)
            pos, speed = r(-70000, 70000), r(-70000, 70000)
            for name, args in (("build_ping", (sid,)), ("build_read", (sid, addr, n)),
                               ("build_write_u8", (sid, addr, v)), ("build_move", (sid, pos, speed, v)),
                               ("build_move", (sid, pos, speed, v, 4))):
                a, b = both(name, *args)
                self.assertEqual(a, b, (name, args))
            self.assertEqual(*both("build_ping", sid, cap=5))

    def test_sync_builders(self):
        r = Rng(3)
        for _ in range(200):
            k = r(0, 34)
            moves = [(r(-1, 255), r(-5000, 5000), r(-5000, 5000), r(0, 255)) for _ in range(k)]
            a, b = both("build_sync_move", moves, cap=r(6, 259))
            self.assertEqual(a[0], b[0], moves)
            if a[0] > 0:
                self.assertEqual(a, b)
            ids = bytes(r(0, 255) for _ in range(r(0, 20)))
            dlen = r(0, 8)
            rows = bytes(r(0, 255) for _ in range(len(ids) * dlen))
            for name, args in (("build_sync_write", (r(0, 255), dlen, ids, rows)),
                               ("build_sync_read", (r(0, 255), dlen, ids)),
                               ("build_sync_read", (56, dlen, list(ids)))):
                a, b = both(name, *args)
                self.assertEqual(a[0], b[0], (name, args))
                if a[0] > 0:
                    self.assertEqual(a, b)

    def test_parsers(self):
        r = Rng(11)
        for _ in range(400):
            raw = bytearray()
            for _ in range(r(0, 3)):
                raw += bytes(r(0, 255) if r(0, 3) else 0xFF for _ in range(r(0, 4)))
                raw += packet(r(0, 255), r(0, 255), bytes(r(0, 255) for _ in range(r(0, 6))))
            if raw and r(0, 1):
                raw[r(0, len(raw) - 1)] ^= r(1, 255)
            n = r(0, len(raw))
            start = r(0, n + 1)
            want_id, want_n = r(-1, 8), r(-1, 6)
            got = []
            for codec in (p, C):
                st = [9] * 5
                got.append((codec.parse_status(raw, n, want_id, want_n, st, start), st))
            self.assertEqual(got[0], got[1], (bytes(raw), n, start, want_id, want_n))
            ids = bytes(r(0, 8) for _ in range(r(1, 6)))
            got = []
            for codec in (p, C):
                offs = [5] * 8
                got.append((codec.parse_sync_offsets(raw, n, ids, r(0, 6), offs), offs))
            self.assertEqual(got[0], got[1])


@unittest.skipIf(C is None, "no stbus C module in this runtime")
class DriverOnCCodecTest(AsyncTestCase):
    async def test_the_same_bytes_and_results(self):
        from esp32motor.st3215.bus import Bus
        from esp32motor.st3215.driver import Driver

        runs = []
        for codec in (p, C):
            vbus = VirtualBus((1, 2, 3), clock=lambda: 0)
            drv = Driver(Bus(VirtualStream(vbus), timeout_us=0), log=lambda *a: None, codec=codec)
            out = [await drv.scan(1, 4), await drv.state(2), await drv.move(1, 1000, 500, 20)]
            await drv.move_many([(1, 100, 1000, 50), (3, 4000, 300, 10)])
            out.append(await drv.sync_state([1, 2, 3, 4]))
            runs.append((out, vbus.received))
        self.assertEqual(runs[0], runs[1])
