# tools/sim.py as a subprocess serving HTTP on a free loopback port, for the
# real-socket and browser tests.
import http.client
import json
import socket
import subprocess
import threading
import time

from support.sim_proc import ROOT, end_process, free_port, sim_command


class Sim:
    def __init__(self, state_dir, *args, runtime="cpython"):
        self.port = free_port()
        self.runtime = runtime
        self.lines = []
        self.p = subprocess.Popen(
            sim_command(runtime, "--http-port", str(self.port), "--state-dir", str(state_dir), "--no-console", *args),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.url = "http://127.0.0.1:%d/" % self.port
        self.wait_for("HTTP on " + self.url)

    def _read(self):
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text, timeout=30):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(text in ln for ln in self.lines):
                return
            if self.p.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError("simulator never printed %r:\n%s" % (text, "\n".join(self.lines)))

    def get(self, path, method="GET", headers=None):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
        try:
            c.request(method, path, headers=headers or {})
            r = c.getresponse()
            body = r.read()
            return r.status, dict(r.getheaders()), body
        finally:
            c.close()

    def json(self, path, status=200):
        st, headers, body = self.get(path)
        assert st == status, (path, st, body)
        assert headers["Content-Type"] == "application/json", headers
        return json.loads(body)

    def raw(self, data, timeout=10):
        # Bytes in, the whole answer out (the server closes after one response).
        with socket.create_connection(("127.0.0.1", self.port), timeout=timeout) as s:
            try:
                s.sendall(data)
            except (BrokenPipeError, ConnectionResetError):
                pass
            out = b""
            while True:
                try:
                    chunk = s.recv(65536)
                except ConnectionResetError:
                    break
                if not chunk:
                    break
                out += chunk
        return out

    def stop(self):
        end_process(self.p)
        self._reader.join(5)  # every line printed is in self.lines
