# The codec and bus cases, shared by CPython (codec_bench, bus_bench) and the
# MicroPython VM (vm_speed): MicroPython-compatible, no host imports.
try:
    from time import ticks_diff, ticks_us  # MicroPython: counts ms in the VM

    def now():
        return ticks_us()

    def elapsed(t0):
        return ticks_diff(ticks_us(), t0) / 1e6
except ImportError:
    from time import perf_counter as now

    def elapsed(t0):
        return now() - t0
try:
    # CPython: the CPU time of this process, for "CPU per cycle" figures (on
    # a busy host the wall clock counts other processes' time slices too)
    from time import process_time as _cpu_now

    def cpu_elapsed(t0):
        return _cpu_now() - t0

    CPU = (_cpu_now, cpu_elapsed)
except ImportError:  # MicroPython: its one clock
    CPU = (now, elapsed)


N_SERVOS = 16
STATE = 15  # the driver's state block: 15 bytes from address 56


def codec_cases(p):
    # The C program's four cases (tools/bench/stbus_core_bench.c), same work
    # per packet: fresh targets per sync write, 2-byte replies to parse.
    buf = bytearray(p.MAX_PACKET)
    ids = list(range(1, N_SERVOS + 1))
    replies = bytearray(N_SERVOS * 8)
    mv = memoryview(replies)
    n = 0
    for k in range(N_SERVOS):
        n += p.build(mv[n:], ids[k], 0, bytes((k * 16, 0x08)))
    st = p.Status()

    def ping(i):
        return p.build_ping(buf, 1 + i % 200)

    def move(i):
        return p.build_move(buf, 1, i % 4096 - 2048, 1000, 50)

    def sync_write(i):
        return p.build_sync_move(buf, [(ids[k], (i + k) % 4096, 1000, 50) for k in range(N_SERVOS)])

    def sync_read(i):
        return len(p.parse_sync_read(replies, n, ids, 2, st))

    return {"build_ping": ping, "build_move": move, "build_sync_write_16": sync_write,
            "parse_sync_read_16": sync_read}


def rate(fn, seconds, rounds=3):
    # Calls per second, best of `rounds`: interference only ever slows a run.
    # Batches of 100 so the clock is read rarely.
    best = 0.0
    for _ in range(rounds):
        count = 0
        t0 = now()
        while True:
            for k in range(100):
                fn(count + k)
            count += 100
            t = elapsed(t0)
            if t >= seconds / rounds:
                break
        best = max(best, count / t)
    return best


def bus_ops(p):
    # (label, request bytes, reply bytes, op(driver, i) -> coroutine).
    b = bytearray(p.MAX_PACKET)
    ids = list(range(1, N_SERVOS + 1))
    moves = [(sid, 2048 + sid, 1000, 50) for sid in ids]
    return [
        ("ping", p.build_ping(b, 1), 6, lambda d, i: d.ping(1)),
        ("read state (15 B)", p.build_read(b, 1, 56, STATE), 6 + STATE, lambda d, i: d.state(1)),
        ("move with ack", p.build_move(b, 1, 2048, 1000, 50), 6, lambda d, i: d.move(1, 1000 + i % 2 * 1000, 1000, 50)),
        ("sync move, 16 servos", p.build_sync_move(b, moves), 0, lambda d, i: d.move_many(moves)),
        ("sync read state, 16", p.build_sync_read(b, 56, STATE, ids), N_SERVOS * (6 + STATE),
         lambda d, i: d.sync_state(ids)),
    ]


def replay_stream(base):
    # A VirtualStream answering from the virtual servos' recorded replies:
    # the first time a request is seen the servos answer it, later its reply
    # is replayed, so what is timed is the driver (a real servo computes its
    # answer on its own CPU).
    class ReplayStream(base):
        def __init__(self, bus):
            base.__init__(self, bus)
            self.replies = {}

        def write(self, buf):
            key = bytes(buf)
            r = self.replies.get(key)
            if r is None:
                before, self._rx = self._rx, b""
                base.write(self, buf)
                r = self.replies[key] = self._rx
                self._rx = before
            self._rx += r
            return len(buf)

    return ReplayStream


async def per_call(drv, op, seconds, rounds=3, clock=None):
    # Seconds per call, best of `rounds`, each timed in bulk (the VM's clock
    # counts milliseconds); clock: (start, elapsed), the wall clock unless given.
    start, took = clock or (now, elapsed)
    best = None
    for _ in range(rounds):
        n = 0
        t0 = start()
        while True:
            for _ in range(10):
                await op(drv, n)
                n += 1
            t = took(t0)
            if t >= seconds / rounds:
                break
        if best is None or t / n < best:
            best = t / n
    return best


def no_yield(asyncio):
    # The VM's asyncio yields through JavaScript timers (a millisecond or
    # more for sleep(0)), a board's in microseconds: with only the driver
    # running, its sleeps become plain coroutine calls.
    async def sleep(t):
        pass

    asyncio.sleep = sleep


async def bus_times(p, Driver, Bus, VirtualBus, VirtualStream, seconds):
    # -> {"ops": [(label, request bytes, reply bytes, s/call of the driver)],
    #     "loop": s/call of a 16-servo sync read on the live virtual servos}
    vbus = VirtualBus(range(1, N_SERVOS + 1))
    quiet = lambda *a: None  # noqa: E731
    drv = Driver(Bus(replay_stream(VirtualStream)(vbus)), log=quiet)
    ops = []
    for label, ntx, nrx, op in bus_ops(p):
        await op(drv, 0)  # record the replies
        await op(drv, 1)
        ops.append((label, ntx, nrx, await per_call(drv, op, seconds)))
    live = Driver(Bus(VirtualStream(vbus)), log=quiet)
    loop = await per_call(live, bus_ops(p)[-1][3], seconds)
    for d in (drv, live):
        if d.stats["timeouts"] or d.stats["bad_replies"]:
            raise RuntimeError("virtual bus errors: %r" % d.stats)
    return {"ops": ops, "loop": loop}


class RecordedBus:
    # A bus (the stbus.Bus interface) answering each request with the reply
    # the live one gave it the first time, copied into rx: what is timed on
    # it is the driver and its codec alone.
    def __init__(self, live):
        self.live = live
        self.rec = {}

    def transact(self, tx, rx, n):
        key = bytes(tx)
        r = self.rec.get(key)
        if r is None:
            got = self.live.transact(tx, rx, n)
            r = self.rec[key] = bytes(rx[:got])
        rx[:len(r)] = r
        return len(r)

    def write(self, tx):
        pass

    def start(self, tx, rx, n):  # the stepped transaction (bus.py): done at once
        self._got = self.transact(tx, rx, n) if n else 0

    def poll(self, slice_us=0):
        return self._got


async def cycle_time(Driver, Bus, VirtualBus, VirtualStream, codec, seconds):
    # CPU seconds per 16-servo telemetry cycle (sync_state) of the driver and
    # its codec on recorded replies.
    vbus = VirtualBus(range(1, N_SERVOS + 1))
    drv = Driver(RecordedBus(Bus(VirtualStream(vbus))), log=lambda *a: None, codec=codec)
    ids = list(range(1, N_SERVOS + 1))
    r = await drv.sync_state(ids)
    if sum(1 for v in r.values() if v) != N_SERVOS:
        raise RuntimeError("virtual servos did not all answer: %r" % r)
    return await per_call(drv, lambda d, i: d.sync_state(ids), seconds, clock=CPU)
