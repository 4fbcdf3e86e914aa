# HTTP control path: GET /motors?a=..&b=.. on the simulator against a bare
# microdot route, same client, same run, same concurrency; and the WebSocket
# command round trip against a bare microdot echo. microdot answers one
# request per connection (it closes after each response, as on the board),
# so every request is a fresh loopback connection.
import asyncio
import base64
import json
import os
import shutil
import struct
import tempfile
import time

from common import Row, bare_server, free_port, percentile, sim_server

SECTION = "http"
TIMEOUT_S = 10.0  # a server that stops answering fails the benchmark, never hangs it


async def _get(port, path):
    return await asyncio.wait_for(_get1(port, path), TIMEOUT_S)


async def _get1(port, path):
    # One request on its own connection -> (status, body).
    r, w = await asyncio.open_connection("127.0.0.1", port)
    try:
        w.write(b"GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n" % path.encode())
        await w.drain()
        data = await r.read()
    finally:
        w.close()
    head, _, body = data.partition(b"\r\n\r\n")
    status = int(head.split(b" ", 2)[1]) if head else 0
    return status, body


async def _load(port, seconds, concurrency):
    # Closed-loop load: `concurrency` workers, each one request at a time.
    lat = []
    errors = [0]
    stop = time.perf_counter() + seconds

    async def worker(k):
        i = k
        while time.perf_counter() < stop:
            a = i % 201 - 100
            path = "/motors?a=%d&b=%d" % (a, -a)
            t0 = time.perf_counter()
            try:
                status, _ = await _get(port, path)
            except (OSError, asyncio.TimeoutError):
                status = 0
            if status == 200:
                lat.append(time.perf_counter() - t0)
            else:
                errors[0] += 1
            i += concurrency

    t0 = time.perf_counter()
    await asyncio.gather(*[worker(k) for k in range(concurrency)])
    return lat, time.perf_counter() - t0, errors[0]


def _cpu_s(pid):
    # User + system CPU seconds of a process and its children (Linux: the
    # unix-port simulator runs under sim.py), or None elsewhere.
    try:
        with open("/proc/%d/stat" % pid) as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        with open("/proc/%d/task/%d/children" % (pid, pid)) as f:
            for child in f.read().split():
                total += _cpu_s(int(child)) or 0.0
        return total
    except (OSError, ValueError, IndexError):
        return None


def _measure(servers, seconds, concurrency, rounds):
    # Short rounds, alternating between the servers, so the drift of a busy
    # machine hits both alike; each gets `seconds` in all. The server's CPU
    # time per request is steadier than req/s when the client is the
    # bottleneck (a loaded machine).
    res = {}
    for name, srv in servers.items():
        asyncio.run(_load(srv.port, 0.1, 2))  # warm up
        res[name] = ([], 0.0, 0, 0.0)
    for _ in range(rounds):
        for name, srv in servers.items():
            c0 = _cpu_s(srv.proc.pid)
            lat, t, err = asyncio.run(_load(srv.port, seconds / rounds, concurrency))
            c1 = _cpu_s(srv.proc.pid)
            old = res[name]
            cpu = old[3] + (c1 - c0 if c0 is not None and c1 is not None else float("nan"))
            res[name] = (old[0] + lat, old[1] + t, old[2] + err, cpu)
    out = {}
    for name, (lat, t, err, cpu) in res.items():
        if not lat:
            raise RuntimeError("%s: no request answered 200 (%d failed)" % (name, err))
        lat.sort()
        per = cpu / len(lat) if lat and cpu == cpu else None
        out[name] = (len(lat) / t, percentile(lat, 0.5), percentile(lat, 0.99), err, per)
    return out


# --- a minimal WebSocket client (RFC 6455: masked client frames) -----------
class WS:
    def __init__(self, reader, writer):
        self.r = reader
        self.w = writer

    @classmethod
    async def connect(cls, port, path="/ws"):
        r, w = await asyncio.wait_for(asyncio.open_connection("127.0.0.1", port), TIMEOUT_S)
        key = base64.b64encode(os.urandom(16))
        w.write(b"GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                b"Sec-WebSocket-Key: %s\r\nSec-WebSocket-Version: 13\r\n\r\n" % (path.encode(), key))
        await w.drain()
        head = await asyncio.wait_for(r.readuntil(b"\r\n\r\n"), TIMEOUT_S)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise RuntimeError("no WebSocket upgrade: %r" % head[:80])
        return cls(r, w)

    async def send(self, text):
        data = text.encode()
        n = len(data)
        head = bytearray([0x81])
        if n < 126:
            head.append(0x80 | n)
        else:
            head.append(0x80 | 126)
            head += struct.pack(">H", n)
        mask = os.urandom(4)
        head += mask
        self.w.write(bytes(head) + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))
        await self.w.drain()

    async def receive(self):
        return await asyncio.wait_for(self._receive(), TIMEOUT_S)

    async def _receive(self):
        b0, b1 = await self.r.readexactly(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", await self.r.readexactly(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", await self.r.readexactly(8))[0]
        data = await self.r.readexactly(n)
        if b0 & 0x0F == 8:
            raise ConnectionError("WebSocket closed")
        return data.decode()

    def close(self):
        self.w.close()


async def _ws_sim(port, n):
    # Motor command -> its reply, and -> the state push showing the change.
    # Paced past the hub's 50 ms push limit so every change is pushed alone.
    ws = await WS.connect(port)
    to_reply, to_state = [], []
    try:
        await ws.receive()  # the state right away
        for i in range(n):
            v = (i % 2) * 40 - 20 + i % 7
            t0 = time.perf_counter()
            await ws.send(json.dumps({"cmd": "motors", "a": v}))
            got_reply = got_state = None
            while got_reply is None or got_state is None:
                msg = json.loads(await ws.receive())
                t = time.perf_counter() - t0
                if msg.get("type") == "reply":
                    got_reply = t
                elif msg.get("type") == "state" and msg["state"]["motors"]["a"] == v:
                    got_state = t
                elif msg.get("type") == "error":
                    raise RuntimeError("WebSocket command refused: %r" % msg)
            to_reply.append(got_reply)
            to_state.append(got_state)
            await asyncio.sleep(0.06)
        await ws.send(json.dumps({"cmd": "motors", "a": 0}))
    finally:
        ws.close()
    return sorted(to_reply), sorted(to_state)


async def _ws_echo(port, n):
    ws = await WS.connect(port)
    lat = []
    try:
        for i in range(n):
            text = json.dumps({"cmd": "motors", "a": i % 100})
            t0 = time.perf_counter()
            await ws.send(text)
            await ws.receive()
            lat.append(time.perf_counter() - t0)
            await asyncio.sleep(0.06)
    finally:
        ws.close()
    return sorted(lat)


def run(quick=False, seconds=4.0, concurrency=8, ws_count=60):
    # The same rows on CPython and under the MicroPython unix port (the app
    # and the bare route each on the one runtime), in the same run.
    rows = []
    for runtime in ("cpython", "micropython"):
        rows += _run(runtime, quick, seconds, concurrency, ws_count)
    return rows


def _run(runtime, quick, seconds, concurrency, ws_count):
    if quick:
        seconds, concurrency, ws_count = 0.3, 2, 3
    state = tempfile.mkdtemp(prefix="bench-sim-")
    try:
        with sim_server(state, free_port(), runtime) as sim, bare_server(free_port(), runtime) as bare:
            res = _measure({"sim": sim, "bare": bare}, seconds, concurrency, max(1, int(seconds / 0.25)))
            reply, state_push = asyncio.run(_ws_sim(sim.port, ws_count))
            echo = asyncio.run(_ws_echo(bare.port, ws_count))
    finally:
        shutil.rmtree(state, ignore_errors=True)
    s, b = res["sim"], res["bare"]
    ms = 1000.0
    on = "" if runtime == "cpython" else ", unix port"
    rows = [
        Row(SECTION, "GET /motors req/s (c=%d)%s" % (concurrency, on), s[0], "req/s", "bare microdot route", b[0]),
        Row(SECTION, "GET /motors p50" + on, s[1] * ms, "ms", "bare p50", b[1] * ms),
        Row(SECTION, "GET /motors p99" + on, s[2] * ms, "ms", "bare p99", b[2] * ms),
        Row(SECTION, "GET /motors server CPU/req" + on, s[4] and s[4] * ms, "ms", "bare CPU/req", b[4] and b[4] * ms),
        Row(SECTION, "WS motors cmd -> reply p50" + on, percentile(reply, 0.5) * ms, "ms", "bare WS echo p50",
            percentile(echo, 0.5) * ms),
        Row(SECTION, "WS motors cmd -> state push p50" + on, percentile(state_push, 0.5) * ms, "ms",
            "bare WS echo p50", percentile(echo, 0.5) * ms),
        Row(SECTION, "WS motors cmd -> state push p99" + on, percentile(state_push, 0.99) * ms, "ms",
            "bare WS echo p99", percentile(echo, 0.99) * ms),
    ]
    if runtime == "cpython":
        rows[0] = rows[0].at_least(0.8)
    if s[3] or b[3]:
        rows.append(Row(SECTION, "failed requests" + on, s[3], "", "bare", b[3]))
    return rows
