# The request-head timeout and refusals on the simulator as a process, once
# per runtime: an idle connection and one with half a head are closed at
# 10 s (checked every second, so by 11 s on an idle machine), quietly; refusals end with a clean close.
import json
import os
import socket
import subprocess
import threading
import time

import pytest

from support.http_sim import Sim
from support.sim_proc import ROOT, free_port
from simulator.unix import micropython_command, micropython_path


@pytest.fixture(scope="module")
def sim(tmp_path_factory, runtime):
    s = Sim(tmp_path_factory.mktemp("sim"), runtime=runtime)
    yield s
    s.stop()


def _closed_after(port, data, out):
    # Seconds until the server closes a connection that sent `data`.
    with socket.create_connection(("127.0.0.1", port), timeout=30) as c:
        t0 = time.monotonic()
        if data:
            c.sendall(data)
        got = c.recv(4096)
        out.append((time.monotonic() - t0, got))


def test_idle_and_half_heads_close_at_ten_seconds(sim):
    results = {}
    threads = []
    for name, data in (("idle", b""), ("half", b"GET /motor/a/50 HTTP/1.1\r\nHost: x\r\n")):
        results[name] = []
        threads.append(threading.Thread(target=_closed_after, args=(sim.port, data, results[name])))
    for t in threads:
        t.start()
    time.sleep(2)
    assert sim.json("/health") == {"healthy": True}  # the others are served meanwhile
    for t in threads:
        t.join(20)
    for name, got in results.items():
        (took, data), = got
        assert data == b"", (name, data)  # closed, nothing answered: no motor moved
        assert 9.0 <= took <= 13.0, (name, took)  # swept each second; 2 s for a loaded runner
    assert sim.json("/state")["motors"]["a"] == 0
    time.sleep(0.5)
    log = "\n".join(sim.lines)
    for bad in ("Traceback", "Task exception", "EBADF", "task failed"):
        assert bad not in log, log


def _answer(port, data):
    # -> (the whole answer, how the connection ended: "close" or "reset")
    with socket.socket() as c:
        # All of data in the kernel at once, so the server reads it at its own
        # pace: a refusal drains what was sent until the client has paused
        # 0.2 s (clients.drain), and a test thread on a loaded host can pause
        # longer in a sendall of 100 KB (the server's close then resets it).
        c.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 2 * len(data))
        c.settimeout(10)
        c.connect(("127.0.0.1", port))
        c.sendall(data)
        out = b""
        while True:
            try:
                chunk = c.recv(65536)
            except ConnectionResetError:
                return out, "reset"
            if not chunk:
                return out, "close"
            out += chunk


@pytest.mark.parametrize("data, status", [
    (b"GET /" + b"a" * 100000 + b" HTTP/1.1\r\n\r\n", b"400"),
    (b"GET /motor/a/5 HTTP/1.1\r\nX-Junk: " + b"j" * 5000 + b"\r\n\r\n", b"400"),
    (b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: 3000\r\n\r\n" + b"x" * 3000, b"413"),
    (b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: 300\r\n\r\n" + b"x" * 300, b"413"),
])
def test_refusals_end_with_a_clean_close(sim, data, status):
    out, end = _answer(sim.port, data)
    assert out.split(b" ", 2)[1] == status, out[:200]
    assert b'{"error": ' in out
    assert end == "close", (end, out[:200])


def test_nothing_of_a_stalled_head_is_left_on_micropython(tmp_path):
    # In one unix-port process: the server and three stalled clients. A close
    # under a waiting read would leave that read's task polling a closed
    # socket for ever (or failing with EBADF); the head timeout cancels it.
    env = dict(os.environ, MICROPYPATH=micropython_path(os.path.join(ROOT, "lib"), os.path.join(ROOT, "tools")))
    r = subprocess.run(micropython_command() + [os.path.join(ROOT, "tests", "unix", "stalled_heads.py"),
                                                str(free_port()), str(tmp_path)],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stderr == "", r
    got = json.loads(r.stdout)
    assert got["during"] >= got["listening"] + 3  # the three were being read
    assert got["after"] == got["listening"] and got["conns"] == 0, got
    assert all(9000 <= t <= 13000 for t in got["closed_ms"]), got  # swept each second; 2 s for a loaded runner
    assert got["answers"] == [0, 0, 0] and got["motors"] == [0, 0, 0, 0], got
