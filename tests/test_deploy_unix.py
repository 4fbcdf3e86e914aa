# tools/deploy.py into a real MicroPython: the unix port's REPL on a pty
# (socat), driven by the real mpremote (offline: mip skipped, microdot from
# the pinned release). The files arrive, the deployed .mpy tree serves
# /health and /config under the unix port, a re-run copies only what
# changed and removes what is stale.
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time

import pytest

from support.http_sim import Sim
from support.sim_proc import ROOT
from simulator.unix import micropython_command

pytestmark = [pytest.mark.skipif(shutil.which("socat") is None, reason="needs Debian's socat (.ci/run installs it)"),
              pytest.mark.xdist_group("build-deploy")]  # deploy compiles into build/deploy (conftest.py)


@pytest.fixture
def repl(tmp_path):
    # -> the pty of a unix-port REPL; it ends with the test.
    link = str(tmp_path / "tty")
    p = subprocess.Popen(["socat", "PTY,link=%s,raw,echo=0" % link,
                          "EXEC:%s,pty,stderr,setsid,ctty,raw,echo=0" % " ".join(micropython_command())],
                         cwd=str(tmp_path), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    end = time.monotonic() + 20
    while not os.path.exists(link):
        assert p.poll() is None and time.monotonic() < end, p.stderr.read()
        time.sleep(0.05)
    time.sleep(0.3)  # the REPL's banner
    yield link
    p.terminate()
    p.wait(10)


def deploy(tty, root, *args):
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "deploy.py"), "--port", tty,
                        "--unix-root", str(root), "--no-mip"] + list(args),
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def _sha(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _tree(root):
    # the deployed files (not the state the firmware keeps beside them)
    got = {}
    for d, _, names in os.walk(root):
        for n in names:
            rel = os.path.relpath(os.path.join(d, n), root)
            if rel.startswith("lib/") or rel in ("boot.py", "main.py"):
                got[rel] = _sha(os.path.join(d, n))
    return got


def test_deploy_into_the_unix_port_then_serve_from_the_deployed_tree(repl, tmp_path):
    root = tmp_path / "board"
    root.mkdir()
    out = deploy(repl, root, "--motors", "two")
    assert "# mip: skipped (--no-mip)" in out and "# reset: skipped (unix port)" in out, out
    # the files arrived, each as built: the package and microdot compiled, the page, boot.py, main.py
    got = _tree(str(root))
    want = {"boot.py": _sha(os.path.join(ROOT, "boot.py")), "main.py": _sha(os.path.join(ROOT, "main.py"))}
    build = os.path.join(ROOT, "build", "deploy")
    for d, _, names in os.walk(build):
        for n in names:
            if n.endswith(".mpy"):
                want[os.path.join("lib", os.path.relpath(os.path.join(d, n), build))] = _sha(os.path.join(d, n))
    want["lib/esp32motor/http/ui.html"] = _sha(os.path.join(ROOT, "lib", "esp32motor", "http", "ui.html"))
    assert got == want
    assert not [p for p in got if p.endswith(".py") and p.startswith("lib/")]  # compiled, no source
    assert json.loads((root / "settings.json").read_text())["motor_mode"] == "two_motor"

    # the deployed tree, not lib/, runs under the port, on the simulated board
    sim = Sim(root, "--lib", str(root / "lib"), runtime="micropython")
    try:
        with open("/proc/%d/task/%d/children" % (sim.p.pid, sim.p.pid)) as f:
            child = int(f.read().split()[0])
        with open("/proc/%d/environ" % child, "rb") as f:
            env = dict(e.split(b"=", 1) for e in f.read().split(b"\0") if b"=" in e)
        path = env[b"MICROPYPATH"].decode().split(":")
        assert str(root / "lib") in path and os.path.join(ROOT, "lib") not in path, path
        assert sim.json("/health") == {"healthy": True}
        assert sim.json("/config") == {"motor_mode": "two_motor", "motor_count": 2, "motors": ["a", "b"]}
    finally:
        sim.stop()

    # again: nothing to copy, the stored mode kept without --motors
    out = deploy(repl, root)
    assert "# files: all %d up to date" % len(want) in out, out
    assert "# motor mode: two_motor, kept" in out
    assert json.loads((root / "settings.json").read_text())["motor_mode"] == "two_motor"

    # a changed file and a stale one of ours on the device: only those
    (root / "lib" / "esp32motor" / "app.mpy").write_bytes(b"old")
    (root / "lib" / "esp32motor" / "gone.mpy").write_bytes(b"stale")
    out = deploy(repl, root)
    assert "# files: 2 changes" in out, out
    cmds = [ln for ln in out.splitlines() if ln.startswith("$ ") and " fs " in ln]
    assert len(cmds) == 1 and cmds[0].count(" cp ") == 1 and "app.mpy" in cmds[0], cmds
    assert ":%s" % (root / "lib" / "esp32motor" / "gone.mpy") in cmds[0] and " rm " in cmds[0]
    assert _tree(str(root)) == want
