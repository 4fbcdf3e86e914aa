# The processes a PC user runs around the servo-bus bridge (README "Use the
# board as a servo adapter"), started and ended together: the virtual bus on
# a pty (stbus_sim.py), the C bridge (stbus_bridge.py) on a pty or a TCP
# port, and socat making a pty of a TCP port. The bridge tests and the
# bridge benchmark (tools/bench/bridge_bench.py) start them through this.
import os
import subprocess
import sys
import time

TOOLS = os.path.dirname(os.path.abspath(__file__))


def wait_path(path, proc=None, timeout=5.0):
    # Until `path` exists; the process ending first, or the timeout, is an error.
    end = time.monotonic() + timeout
    while not os.path.exists(path):
        if (proc is not None and proc.poll() is not None) or time.monotonic() > end:
            raise RuntimeError("%s never appeared" % path)
        time.sleep(0.02)


class Procs:
    def __init__(self, folder):
        self.folder = str(folder)
        self.procs = []
        self.n = 0

    def path(self, name):
        # A new name in the folder for a link (a pty) or a file.
        self.n += 1
        return os.path.join(self.folder, "%s%d" % (name, self.n))

    def popen(self, cmd, stderr=subprocess.PIPE, **kw):
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=stderr, text=True, **kw)
        self.procs.append(p)
        return p

    def virtual_bus(self, *args):
        # stbus_sim.py (`--ids 1,2 --fault-rate 0.1` ...): -> the link of its pty
        link = self.path("stbus")
        p = self.popen([sys.executable, os.path.join(TOOLS, "stbus_sim.py"), "--link", link] + list(args))
        pty = p.stdout.readline().strip()
        if not pty.startswith("/dev/") or os.path.realpath(link) != os.path.realpath(pty):
            raise RuntimeError("stbus_sim.py made no pty: %s" % p.stderr.read())
        return link

    def c_bridge(self, bus, tcp=False, *extra):
        # stbus_bridge.py on the bus: -> the link of its pty, or its TCP port
        cmd = [sys.executable, os.path.join(TOOLS, "stbus_bridge.py"), "--bus", bus] + list(extra)
        link = None
        if tcp:
            cmd += ["--tcp", "0"]
        else:
            link = self.path("ttyBRIDGE")
            cmd += ["--pty", link]
        p = self.popen(cmd)
        first = p.stdout.readline().strip()
        if not first:
            raise RuntimeError("stbus_bridge.py did not start: %s" % p.stderr.read())
        return int(first) if tcp else link

    def socat(self, port, first_line=None):
        # A pty bridged to the TCP port, as the README tells a PC user to make
        # one; with a token, that line goes first (the README's recipe).
        link = self.path("ttyTCP")
        if first_line is None:
            far = "TCP:127.0.0.1:%d,nodelay" % port
        else:
            far = "SYSTEM:{ echo %s; cat; } | socat - TCP\\:127.0.0.1\\:%d\\,nodelay" % (first_line, port)
        p = self.popen(["socat", "PTY,link=%s,rawer" % link, far])
        wait_path(link, p)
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
            if p.stderr:
                p.stderr.close()
        self.procs = []
