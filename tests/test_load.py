# Load: the simulator's application serves 2 000 mixed HTTP requests from 8
# concurrent clients plus 4 WebSocket clients over 127.0.0.1 with zero errors,
# and the firmware's own allocations (tracemalloc, filtered to lib/ and
# microdot) do not grow after warm-up. Figures are printed.
import asyncio
import http.client
import json
import os
import threading
import time
import tracemalloc

from websockets.sync.client import connect

from esp32motor.app import App
from support.sim_proc import Sim, free_port
from simulator.board import SimBoard

CLIENTS = 4  # with 4 WebSockets: the 8 client sockets the server holds at once
REQUESTS = 2000
WS_CLIENTS = 4
WS_MESSAGES = 150


def _mix(i):
    # (path, expected status): reads, motor and servo commands, and rejects.
    p = (i * 7) % 100 - 50
    return (
        ("/state", 200), ("/motors?a=%d&b=%d" % (p, -p), 200), ("/servo/%d" % (i % 181), 200),
        ("/battery", 200), ("/config", 200), ("/motor/c/%d" % p, 200), ("/health", 200),
        ("/settings", 200), ("/motor/x/5", 400), ("/servo/181", 400), ("/motors", 200), ("/nope", 404),
        ("/st", 200), ("/", 200),
    )[i % 14]


def _firmware_bytes(snapshot):
    keep = [tracemalloc.Filter(True, "*/lib/esp32motor/*"), tracemalloc.Filter(True, "*/microdot/*")]
    return sum(s.size for s in snapshot.filter_traces(keep).statistics("filename"))


def _settle():
    # Let the server finish closing the last sockets, then free the cycles
    # (asyncio stream writers and their bound methods) the collector owns.
    import gc

    time.sleep(0.5)
    gc.collect()


def _rss_kb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def wave(port, errors):
    # 2 000 requests on 8 HTTP clients with 4 WebSockets alongside -> seconds;
    # every failure is appended to errors.
    counter = [0]
    lock = threading.Lock()

    def next_index():
        with lock:
            counter[0] += 1
            return counter[0] - 1 if counter[0] <= REQUESTS else None

    def http_client():
        while True:
            i = next_index()
            if i is None:
                return
            path, want = _mix(i)
            try:
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
                c.request("GET", path)
                r = c.getresponse()
                body = json.loads(r.read())
                c.close()
                if r.status != want or (want != 200) != ("error" in body):
                    errors.append((path, r.status, body))
            except Exception as e:  # any failure is an error of the run
                errors.append((path, repr(e)))

    def ws_client(k):
        try:
            with connect("ws://127.0.0.1:%d/ws" % port, open_timeout=10) as ws:
                replies = pushes = 0
                for n in range(WS_MESSAGES):
                    ws.send(json.dumps({"cmd": "heartbeat"} if n % 3 else {"cmd": "motors", "d": (n + k) % 50}))
                    while True:
                        m = json.loads(ws.recv(10))
                        if m["type"] == "state":
                            pushes += 1
                            continue
                        # a heartbeat while another socket holds control is refused (409)
                        if m["type"] != "reply" and not (m.get("cmd") == "heartbeat" and m.get("status") == 409):
                            errors.append(("ws", m))
                        replies += 1
                        break
                if replies != WS_MESSAGES or not pushes:
                    errors.append(("ws", replies, pushes))
        except Exception as e:
            errors.append(("ws", repr(e)))

    # (4 HTTP clients with the 4 WebSockets: the socket cap)
    threads = [threading.Thread(target=http_client) for _ in range(CLIENTS)]
    threads += [threading.Thread(target=ws_client, args=(k,)) for k in range(WS_CLIENTS)]
    t0 = time.time()
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    return time.time() - t0


def test_mixed_load(tmp_path):
    board = SimBoard(str(tmp_path), http_port=free_port())
    board.factory_settings = {"radio_mode": "wifi", "wifi_ssid": "simulated"}
    logs = []
    app = App(board, log=lambda *a: logs.append(" ".join(str(x) for x in a)))
    loop = asyncio.new_event_loop()
    server = threading.Thread(target=lambda: loop.run_until_complete(app.run()), daemon=True)
    server.start()
    end = time.time() + 20
    while not any(line.startswith("HTTP on") for line in logs):
        assert time.time() < end, logs
        time.sleep(0.05)
    port = board.http_port
    errors = []

    tracemalloc.start(1)
    try:
        wave(port, errors)  # warm-up: every path, every buffer, the first sockets
        _settle()
        snap1 = tracemalloc.take_snapshot()
        base, base_rss = _firmware_bytes(snap1), _rss_kb()
        took = wave(port, errors)
        _settle()
        snap2 = tracemalloc.take_snapshot()
        after, after_rss = _firmware_bytes(snap2), _rss_kb()
        if os.environ.get("LOAD_DEBUG"):  # where it grew, line by line
            keep = [tracemalloc.Filter(True, "*/lib/esp32motor/*"), tracemalloc.Filter(True, "*/microdot/*")]
            for d in snap2.filter_traces(keep).compare_to(snap1.filter_traces(keep), "lineno")[:12]:
                print(d)

    finally:
        tracemalloc.stop()
        loop.call_soon_threadsafe(app.stop, "test")
        server.join(10)
        loop.run_until_complete(asyncio.sleep(0.05))  # the cancelled tasks finish
        loop.close()
        app.shutdown("test")
    print("load: %d requests from %d clients + %d WebSockets x %d messages in %.1f s, %d errors; "
          "firmware heap after warm-up %d -> %d bytes (%+d), process RSS %d -> %d kB"
          % (REQUESTS, CLIENTS, WS_CLIENTS, WS_MESSAGES, took, len(errors), base, after, after - base,
             base_rss, after_rss))
    assert errors == [], errors[:5]
    assert not any("Traceback" in line or "task failed" in line for line in logs), logs
    # One leaked object per request would be 100 kB or more; what remains is
    # allocator noise (free lists, in-flight buffers at the snapshot).
    assert after - base < 24 * 1024, (base, after)


def test_mixed_load_on_the_simulator_process(tmp_path, runtime):
    # The same wave against tools/sim.py as a process, once per runtime:
    # zero errors and nothing alarming in its log. (The heap check is the
    # in-process test's, CPython's tracemalloc; the unix port's heap is
    # measured by make bench.)
    sim = Sim(tmp_path, "--no-console", runtime=runtime)
    errors = []
    try:
        took = wave(sim.port, errors)
        assert sim.get("/health") == (200, {"healthy": True})
    finally:
        log = sim.stop()
    print("load on %s: %d requests + %d WebSockets x %d messages in %.1f s, %d errors"
          % (runtime, REQUESTS, WS_CLIENTS, WS_MESSAGES, took, len(errors)))
    assert errors == [], errors[:5]
    assert not any(bad in log for bad in ("Traceback", "task failed", "Task exception")), log[-3000:]
