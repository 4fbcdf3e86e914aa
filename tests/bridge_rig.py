# Test rig for the servo-bus bridge: processes a PC user would run (the C bridge on
# the host, socat making a pty of a TCP port), each ended with the test.
import os
import socket
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class Procs:
    def __init__(self, tmp_path):
        self.tmp = tmp_path
        self.procs = []
        self.n = 0

    def path(self, name):
        self.n += 1
        return str(self.tmp / ("%s%d" % (name, self.n)))

    def popen(self, cmd, **kw):
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
        self.procs.append(p)
        return p

    def c_bridge(self, bus, tcp=False, *extra):
        # tools/stbus_bridge.py: -> the pty link, or the TCP port
        cmd = [sys.executable, os.path.join(ROOT, "tools", "stbus_bridge.py"), "--bus", bus] + list(extra)
        link = None
        if tcp:
            cmd += ["--tcp", "0"]
        else:
            link = self.path("ttyBRIDGE")
            cmd += ["--pty", link]
        p = self.popen(cmd)
        first = p.stdout.readline().strip()
        assert first, p.stderr.read()
        return int(first) if tcp else link

    def socat(self, port, first_line=None):
        # A pty bridged to the TCP port, as the README tells a PC user to make one;
        # with a token, the line goes first (the README's recipe).
        link = self.path("ttyTCP")
        if first_line is None:
            far = "TCP:127.0.0.1:%d,nodelay" % port
        else:
            far = "SYSTEM:{ echo %s; cat; } | socat - TCP\\:127.0.0.1\\:%d\\,nodelay" % (first_line, port)
        self.popen(["socat", "PTY,link=%s,rawer" % link, far])
        deadline = time.monotonic() + 5
        while not os.path.exists(link):
            assert time.monotonic() < deadline, "socat made no pty"
            time.sleep(0.02)
        time.sleep(0.1)  # connected
        return link

    def close(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            p.stdout.close()
            p.stderr.close()


def connect(port, timeout=5.0):
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def recv_exactly(s, n, timeout=2.0):
    s.settimeout(timeout)
    out = b""
    while len(out) < n:
        try:
            d = s.recv(n - len(out))
        except socket.timeout:
            break
        if not d:
            break
        out += d
    return out
