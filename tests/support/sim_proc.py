# The simulator as a subprocess for end-to-end tests: stdin is a pipe (the
# serial console), stdout carries console answers, stderr the log; both
# are kept, every byte, so a test can search all the simulator printed.
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# The two runtimes of the simulator (conftest's `runtime` fixture): the
# same application on CPython and under the MicroPython unix port.
RUNTIMES = ("cpython", "micropython")


def sim_command(runtime="cpython", *args):
    # tools/sim.py on `runtime`, with args
    assert runtime in RUNTIMES, runtime
    # A coroutine left un-awaited anywhere is an error on CPython (its warning
    # is printed, and tests look for it: tests/test_console_sim.py).
    cmd = [sys.executable, "-u", "-W", "error::RuntimeWarning", os.path.join(ROOT, "tools", "sim.py")]
    if runtime != "cpython":
        cmd += ["--runtime", runtime]
    return cmd + list(args)


# Parallel test workers (pytest-xdist) each take only their share of the
# ports (port // 2 modulo the worker count: the kernel hands out mostly odd
# ones), so a port one worker picked and has not bound yet is never another
# worker's pick; and one worker does not pick a port twice within 200.
_WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:])
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
_picked = []


def free_port():
    while True:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if (port >> 1) % _WORKERS == _WORKER and port not in _picked:
            _picked[:] = _picked[-200:] + [port]
            return port


def wait_port(port, timeout=20):
    end = time.time() + timeout
    while time.time() < end:
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return
        except OSError:
            time.sleep(0.1)
    raise AssertionError("port %d never opened" % port)


def children(pid):
    # The direct children of a process (Linux), e.g. the unix port under sim.py.
    try:
        with open("/proc/%d/task/%d/children" % (pid, pid)) as f:
            return [int(c) for c in f.read().split()]
    except OSError:
        return []


def end_process(p, sig=None):
    # Ask politely (SIGTERM or `sig`), then insist.
    if p.poll() is None:
        if sig is None:
            p.terminate()
        else:
            p.send_signal(sig)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class Sim:
    def __init__(self, state_dir, *args, http=True, runtime="cpython"):
        self.port = free_port()
        self.runtime = runtime
        cmd = sim_command(runtime, "--state-dir", str(state_dir), "--http-port", str(self.port), *args)
        self.p = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE)
        self.out = bytearray()   # console answers
        self.err = bytearray()   # log lines
        self._lines = []
        self._lock = threading.Lock()
        self._pumps = [threading.Thread(target=self._pump, args=(stream, buf), daemon=True)
                       for stream, buf in ((self.p.stdout, self.out), (self.p.stderr, self.err))]
        for t in self._pumps:
            t.start()
        if http:
            self.wait_for("HTTP on http://127.0.0.1:%d/" % self.port)

    def _pump(self, stream, buf):
        while True:
            b = stream.read1(4096) if hasattr(stream, "read1") else stream.read(1)
            if not b:
                return
            with self._lock:
                buf.extend(b)

    def printed(self):
        with self._lock:
            return bytes(self.out) + bytes(self.err)

    def log(self):
        return self.printed().decode("utf-8", "replace")

    def wait_for(self, needle, timeout=20, where="log"):
        end = time.time() + timeout
        while time.time() < end:
            text = self.log() if where == "log" else bytes(self.out).decode("utf-8", "replace")
            if needle in text:
                return text
            if self.p.poll() is not None:
                time.sleep(0.2)
                if needle in self.log():
                    return self.log()
                raise AssertionError("simulator exited (%s) before %r:\n%s" % (self.p.returncode, needle, self.log()))
            time.sleep(0.02)
        raise AssertionError("%r not seen in:\n%s" % (needle, self.log()))

    def answers(self):
        with self._lock:
            return bytes(self.out).decode("utf-8", "replace").splitlines()

    def say(self, line, timeout=30):
        # One console line -> its one-line answer. The console answers once the
        # app is up (app.booted): in BLE mode the boot scan alone took 2 s on
        # a lightly loaded host and more than 10 s beside other tests; the
        # timeout only bounds "never", a passing test waits for the answer.
        n = len(self.answers())
        self.p.stdin.write(line.encode() + b"\n")
        self.p.stdin.flush()
        end = time.time() + timeout
        while time.time() < end:
            a = self.answers()
            if len(a) > n:
                return a[n]
            time.sleep(0.01)
        raise AssertionError("no answer to %r:\n%s" % (line, self.log()))

    def get(self, path, headers=None):
        # -> (status, JSON body)
        req = urllib.request.Request("http://127.0.0.1:%d%s" % (self.port, path), headers=headers or {})
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    def stop(self, sig=None):
        end_process(self.p, sig)
        for t in self._pumps:  # they drain what is left (a loaded host is slow to)
            t.join(5)
        return self.log()

    def kill(self):
        # A power cut: SIGKILL, to the unix port under sim.py first (left
        # alone it would see its parent gone and stop cleanly).
        for pid in children(self.p.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        self.p.kill()
        self.p.wait()
