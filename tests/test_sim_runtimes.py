# The simulator's second runtime: `tools/sim.py --runtime micropython` (make
# sim RUNTIME=micropython) runs the same application under the pinned
# MicroPython unix port; what the port cannot do is refused in one line.
import os
import subprocess

import pytest

from esp32motor import VERSION
from support.http_sim import Sim
from support.sim_proc import ROOT, free_port, sim_command
from support.sim_proc import Sim as SimProc


@pytest.mark.parametrize("flags, word", [
    (("--stbus", "/dev/ttyUSB0"), "--stbus"),
    (("--radio", "ble"), "BLE"),
    (("--ble", "tcp-client:127.0.0.1:1"), "BLE"),
])
def test_what_the_port_cannot_run_is_one_line_and_an_error(tmp_path, flags, word):
    r = subprocess.run(sim_command("micropython", "--state-dir", str(tmp_path), "--http-port", str(free_port()),
                                   *flags), capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2, r
    assert r.stdout == "" and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith("sim: ") and word in r.stderr and "CPython" in r.stderr


def _children(pid):
    with open("/proc/%d/task/%d/children" % (pid, pid)) as f:
        return [int(c) for c in f.read().split()]


def _cmdline(pid):
    with open("/proc/%d/cmdline" % pid, "rb") as f:
        return f.read().split(b"\0")


def test_the_unix_port_serves_the_same_app(tmp_path):
    sim = Sim(tmp_path, "--motors", "two", runtime="micropython")
    try:
        # the launcher's one child is the port running the simulator's entry (tools/simulator/mpy.py)
        (child,) = _children(sim.p.pid)
        cmd = _cmdline(child)
        assert os.path.basename(cmd[1] if cmd[0].endswith(b"python3") else cmd[0]) == b"micropython", cmd
        assert cmd[-3:-1] == [b"-m", b"simulator.mpy"], cmd
        assert sim.json("/config") == {"motor_mode": "two_motor", "motor_count": 2, "motors": ["a", "b"]}
        assert sim.json("/motors?a=40") == {"a": 40, "b": None}
    finally:
        sim.stop()
    assert sim.p.returncode == 0
    assert "motors stopped: terminated" in sim.lines and "simulator stopped, motors off" in sim.lines
    # microdot is the venv's pinned package, linked, never copied
    link = os.path.join(ROOT, "build", "unix-path", "microdot")
    import microdot

    assert os.path.islink(link) and os.path.realpath(link) == os.path.dirname(os.path.realpath(microdot.__file__))


def test_make_sim_takes_the_runtime():
    out = subprocess.run(["make", "-n", "sim", "RUNTIME=micropython", "SIM_ARGS=--motors two"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    assert "tools/sim.py --runtime micropython --motors two" in out, out
    out = subprocess.run(["make", "-n", "sim"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert "tools/sim.py --runtime cpython" in out, out


def test_the_version_line_and_the_readme_name_the_ports_own_release(tmp_path):
    # The pinned package's interpreter says which MicroPython it is (1.28.0.2
    # is a preview build past v1.28.0): `version` repeats it, a preview's
    # suffix included, and the README says which it is.
    from simulator.unix import micropython_command

    v = subprocess.run(micropython_command() + ["-c", "import sys; print(sys.implementation.version)"],
                       capture_output=True, text=True, check=True, timeout=30).stdout
    v = eval(v)  # a tuple of numbers and a text, as the port prints it
    want = ".".join(str(n) for n in v[:3]) + ("-" + v[3] if len(v) > 3 and v[3] else "")
    sim = SimProc(tmp_path, runtime="micropython")
    try:
        assert sim.say("version") == "version: esp32motor %s (MicroPython %s, four_motor)" % (VERSION, want)
    finally:
        sim.stop()
    with open(os.path.join(ROOT, "README.md")) as f:
        readme = f.read()
    assert "reports itself as v%s" % want in readme
