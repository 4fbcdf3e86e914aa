# Shared by the benchmarks: one result row, the machine description, the
# table, and small helpers (free port, percentiles, subprocess start-up).
import os
import platform
import socket
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SIM = os.path.join(ROOT, "tools", "sim.py")
BARE = os.path.join(HERE, "bare_app.py")


class Row:
    # One figure against its baseline, measured in the same run.
    # ratio = value / base; `target` is a note on ratio (">= 0.8") or on the
    # value ("<= 64 KiB"), `met` whether this run met it (None: no target).
    def __init__(self, section, name, value, unit, base_name, base, target="", met=None):
        self.section = section
        self.name = name
        self.value = value
        self.unit = unit
        self.base_name = base_name
        self.base = base
        self.target = target
        self.met = met

    @property
    def ratio(self):
        if self.value is None or not self.base:
            return None
        return self.value / self.base

    def at_least(self, ratio):
        # Sets target/met for "ratio >= x".
        self.target = ">= %gx" % ratio
        self.met = self.ratio is not None and self.ratio >= ratio
        return self

    def at_most(self, limit, label):
        self.target = "<= %s" % label
        self.met = self.value is not None and self.value <= limit
        return self


def fmt_num(v):
    if v is None:
        return "-"
    a = abs(v)
    if a >= 1e6:
        return "%.2fM" % (v / 1e6)
    if a >= 1e4:
        return "%.1fk" % (v / 1e3)
    if a >= 1000:
        return "%.0f" % v
    if a >= 100:
        return "%.1f" % v
    if a >= 10:
        return "%.2f" % v
    return "%.3f" % v


def table(rows):
    # A Markdown table: pastes into the README as it is.
    head = ("benchmark", "figure", "value", "baseline", "value", "ratio", "target")
    out = [head, tuple("---" for _ in head)]
    for r in rows:
        target = r.target
        if r.met is not None:
            target = "%s %s" % (target, "met" if r.met else "MISSED")
        unit = " " + r.unit if r.unit else ""
        out.append((r.section, r.name, fmt_num(r.value) + unit, r.base_name,
                    fmt_num(r.base) + (unit if r.base is not None else ""),
                    "-" if r.ratio is None else "%.2fx" % r.ratio, target.strip()))
    widths = [max(len(line[i]) for line in out) for i in range(len(head))]
    lines = []
    for line in out:
        cells = [c.ljust(widths[i]) if line[1] != "---" else "-" * widths[i] for i, c in enumerate(line)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(cmd):
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=20)
        return (out.stdout or out.stderr).strip().splitlines()[0]
    except (OSError, IndexError, subprocess.SubprocessError):
        return "not found"


def machine():
    return [
        "CPU: %s, %d cores (%s)" % (_cpu_model(), os.cpu_count() or 0, platform.machine()),
        "OS: %s %s" % (platform.system(), platform.release()),
        "Python: %s %s" % (platform.python_implementation(), platform.python_version()),
        "Node: %s" % _version(["node", "--version"]),
        "C compiler: %s" % _version([os.environ.get("STBUS_CC", "gcc"), "--version"]),
    ]


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def percentile(sorted_values, q):
    if not sorted_values:
        return None
    i = min(len(sorted_values) - 1, max(0, int(round(q * (len(sorted_values) - 1)))))
    return sorted_values[i]


class Server:
    # A server script as a subprocess on a free loopback port; `started_s` is
    # the time from launch to its "HTTP on" line.
    def __init__(self, argv, port, timeout=30.0, env=None):
        self.port = port
        self.lines = []
        self._up = None  # the time "HTTP on" was read; "exited" at EOF before it
        self._seen = threading.Event()
        t0 = time.perf_counter()
        self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, cwd=ROOT, env=env)
        # Read on a thread until the end: a full pipe would stall the server.
        threading.Thread(target=self._read, daemon=True).start()
        if not self._seen.wait(timeout) or self._up == "exited":
            self.stop()
            why = "exited before listening" if self._up == "exited" else "not listening after %g s" % timeout
            raise RuntimeError("server %s:\n%s" % (why, "".join(self.lines[-20:])))
        self.started_s = self._up - t0

    def _read(self):
        for line in self.proc.stdout:
            if len(self.lines) < 1000:
                self.lines.append(line)
            if self._up is None and line.startswith("HTTP on "):
                self._up = time.perf_counter()
                self._seen.set()
        if self._up is None:
            self._up = "exited"
            self._seen.set()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def sim_server(state_dir, port, runtime="cpython"):
    # runtime "micropython": the same app under the unix port (sim.py stays
    # the parent: count its child's CPU too)
    return Server([sys.executable, SIM, "--state-dir", state_dir, "--http-port", str(port), "--runtime", runtime],
                  port)


def bare_server(port, runtime="cpython"):
    # the bare microdot app on the same runtime (the unix port: the same binary)
    if runtime == "cpython":
        return Server([sys.executable, BARE, "--http-port", str(port)], port)
    sys.path.insert(0, os.path.join(ROOT, "tools"))
    from simulator.unix import micropython_command, micropython_path

    env = dict(os.environ, MICROPYPATH=micropython_path(HERE))
    return Server(micropython_command() + [BARE, "--http-port", str(port)], port, env=env)
