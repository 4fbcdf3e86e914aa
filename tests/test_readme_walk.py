# The README as a newcomer reads it: every command in its sh blocks (and
# every inline `curl ...`) is either run here, in the order written, in a
# fresh checkout-like folder with no venv activated, or named below with the
# reason it cannot run in a test (a board, ESP-IDF, root) or the test that
# walks it. A README command that is neither fails the test, so a new
# example gets walked or an explicit reason.
#
# The only rewrites: the board's address (192.168.1.100) and the simulator's
# 8080 become the walked simulator's free loopback port, and each simulator
# gets that port (--http-port), so the walk never collides with anything.
import json
import os
import re
import shlex
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

from esp32motor import VERSION
from support.sim_proc import ROOT, Sim, free_port

README = os.path.join(ROOT, "README.md")

# (pattern, how): "sim", "sim-ble", "pipe", "deploy-dry", "stbus", "curl", or
# the reason the line is not run here.
RULES = [
    (r"^make sim$", "sim"),
    (r'^make sim SIM_ARGS="--motors two --radio ble"$', "sim-ble"),
    (r"^printf .* \| \.venv/bin/python tools/sim\.py --exit-at-eof 2>sim\.log$", "pipe"),
    (r"^\.venv/bin/python tools/deploy\.py --dry-run ", "deploy-dry"),
    (r"^\.venv/bin/python tools/stbus_sim\.py --link \./stbus ", "stbus"),
    (r"^curl ", "curl"),
    (r"^make test$", "not here: it is what runs this test"),
    (r"^mosquitto_(sub|pub) -h 192\.168\.1\.10 ",
     "a broker on the LAN; the MQTT tests run the same topics against a local mosquitto"),
    (r"^socat PTY,link=\$HOME/ttyBUS,rawer .*192\.168\.1\.100\\?:3333",
     "a board's TCP bridge on the LAN; tests/test_bridge_tcp_sim.py runs socat on the simulator's"),
    (r"^\.venv/bin/python tools/ota\.py --host ",
     "needs a board on WiFi and its key (<key>); tests/test_ota_sim.py runs tools/ota.py on the simulator"),
    (r"--leave-safe-mode'?$", "the shape of the safe-mode hint: tests/test_sim_traps.py runs the printed one"),
    (r"^make bench", "tests/test_bench.py runs every benchmark (--quick)"),
    (r"^sudo apt-get install ", "needs root; .ci/run installs valgrind and chromium on CI"),
    (r"^\.venv/bin/esptool .*--port /dev/ttyUSB0", "needs a board on a serial port"),
    (r"^\.venv/bin/python tools/deploy\.py --port /dev/ttyUSB0", "needs a board (tests/test_deploy.py runs it on a fake)"),
    (r"^(git clone|~/esp-idf/install\.sh|\. ~/esp-idf/export\.sh|make -C ~/micropython)",
     "sets up ESP-IDF and MicroPython (gigabytes); tests/test_manifest.py checks make firmware's recipe"),
    (r"^make firmware ", "needs ESP-IDF (tests/test_manifest.py runs the recipe on stand-ins)"),
    (r"^(make package-json && make test && git commit|cp build/firmware-|git push origin)",
     "making a release: needs ESP-IDF and a remote"),
    (r"^\.venv/bin/python -m bumble\.apps\.controllers tcp-server:127\.0\.0\.1:9000 ",
     "tests/test_ble_transport.py walks the BLE recipe"),
    (r"^\.venv/bin/python tools/sim\.py --radio ble --ble tcp-client:127\.0\.0\.1:9000$",
     "tests/test_ble_transport.py walks the BLE recipe"),
    (r"^\.venv/bin/python tools/ble_central\.py tcp-client:127\.0\.0\.1:9001 ",
     "tests/test_ble_transport.py walks the BLE recipe"),
]


def readme_commands():
    # -> [(command, how)] in README order: sh blocks, then inline curl and
    # make sim examples where they appear.
    text = open(README).read()
    found = []
    for m in re.finditer(r"```sh\n(.*?)```|`((?:curl|make sim SIM_ARGS=)[^`]*)`", text, re.S):
        lines = m.group(1).replace("\\\n", " ").splitlines() if m.group(1) is not None else [m.group(2)]
        for line in lines:
            line = re.sub(r"\s+#.*$", "", line).strip()  # a comment after the command
            if line and not line.startswith("#"):
                found.append((m.start(), line))
    out = []
    for _, line in found:
        how = next((h for pat, h in RULES if re.search(pat, line)), None)
        out.append((line, how))
    return out


def test_every_readme_command_is_walked_or_has_a_reason():
    cmds = readme_commands()
    assert len(cmds) > 30
    missing = [c for c, how in cmds if how is None]
    assert not missing, "README commands this walk neither runs nor explains: %r" % missing
    assert {"sim", "sim-ble", "pipe", "deploy-dry", "stbus", "curl"} <= {h for c, h in cmds}


@pytest.fixture
def checkout(tmp_path):
    # What a newcomer has after `git clone` and `make venv`: the tree, with
    # .venv (and the build cache) shared, so state (.sim/, sim.log) lands here.
    d = tmp_path / "checkout"
    d.mkdir()
    os.makedirs(os.path.join(ROOT, "build"), exist_ok=True)  # a fresh clone has none yet
    for name in ("Makefile", "lib", "tools", "tests", "firmware", "boot.py", "main.py", "manifest.py",
                 "package.json", "requirements.txt", "requirements-test.txt", "requirements.lock", ".venv", "build"):
        os.symlink(os.path.join(ROOT, name), d / name)
    return d


def newcomer_env():
    # No venv activated, nothing of ours on PATH.
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH", "SIM_VIA", "MPREMOTE")}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "/usr/bin:/bin").split(os.pathsep)
                                  if not p.startswith(os.path.join(ROOT, ".venv")))
    return env


def with_port(cmd, port):
    # The simulator of a README line on the walk's own port.
    if cmd.startswith("make sim"):
        m = re.match(r'make sim SIM_ARGS="(.*)"$', cmd)
        return 'make sim SIM_ARGS="--http-port %d%s"' % (port, (" " + m.group(1)) if m else "")
    return cmd.replace("tools/sim.py", "tools/sim.py --http-port %d" % port, 1)


class Running:
    def __init__(self, cmd, cwd, wait_for):
        self.log = open(os.path.join(cwd, "walk-%d.log" % id(self)), "w+")
        self.p = subprocess.Popen(["bash", "-c", "exec " + cmd], cwd=cwd, env=newcomer_env(), stdin=subprocess.PIPE,
                                  stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        end = time.time() + 60
        while wait_for not in self.text():
            assert self.p.poll() is None and time.time() < end, "%s:\n%s" % (cmd, self.text())
            time.sleep(0.05)

    def text(self):
        if not self.log.closed:
            self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def stop(self):
        # Ctrl-C, as a user stops it: the terminal signals make and the
        # simulator under it; then wait until every process of it is gone.
        if self.p.poll() is None:
            os.killpg(self.p.pid, 2)
        try:
            self.p.wait(15)
        except subprocess.TimeoutExpired:
            pass
        end = time.time() + 15
        while True:
            # reap the leader once it has exited: a zombie still counts as a
            # member of its group, and the loop would never end (make slower
            # than 15 s to exit on a loaded host left one)
            self.p.poll()
            try:
                os.killpg(self.p.pid, 0 if time.time() < end else 9)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        self.p.wait()
        self.log.close()
        return self.text()


def curl(cmd, base):
    # A README curl line, on the walked simulator: -> (status, body text).
    words = shlex.split(cmd)[1:]
    headers = {}
    while words[0] == "-H":
        k, v = words[1].split(":", 1)
        headers[k.strip()] = v.strip()
        words = words[2:]
    (url,) = words
    url = re.sub(r"^http://(192\.168\.1\.100|127\.0\.0\.1:8080)", base, url)
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=10) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()


def test_walk_the_readme_on_the_simulator(checkout):
    cmds = readme_commands()
    port = free_port()
    base = "http://127.0.0.1:%d" % port
    sim = Running(with_port("make sim", port), checkout, "HTTP on %s/" % base)
    failed = []
    try:
        # /radio/ble reboots into BLE (HTTP ends): walked last
        later = [c for c, how in cmds if how == "curl" and "/radio/ble" in c]
        for c in [c for c, how in cmds if how == "curl" and c not in later] + later:
            status, body = curl(c, base)
            try:
                json.loads(body)
            except ValueError:
                status = "not JSON: %r" % body[:80]
            if status != 200:
                failed.append((c, status, body[:200]))
        sim_log = sim.text()
    finally:
        log = sim.stop()
    assert not failed, "README curl examples that fail in order:\n%s" % "\n".join(map(repr, failed))
    assert "Traceback" not in log and "never awaited" not in log, log
    assert "rebooting: radio mode ble" in sim_log or "rebooting: radio mode ble" in log


@pytest.mark.xdist_group("build-deploy")  # its deploy dry run compiles into build/deploy (conftest.py)
def test_walk_the_readme_simulator_flags_and_tools(checkout):
    cmds = dict((how, c) for c, how in reversed(readme_commands()))
    port = free_port()
    # make sim SIM_ARGS="--motors two --radio ble" on a fresh state dir
    sim = Running(with_port(cmds["sim-ble"], port), checkout, "radio: BLE mode, advertising")
    log = sim.stop()
    assert "Traceback" not in log and "simulator stopped, motors off" in log, log
    (checkout / ".sim").rename(checkout / ".sim-ble")  # what `make clean` would do between them

    # the piped console example, answers on stdout, the log in sim.log
    r = subprocess.run(["bash", "-c", with_port(cmds["pipe"], free_port())], cwd=checkout, env=newcomer_env(),
                       capture_output=True, text=True, timeout=120)
    out = r.stdout.splitlines()
    assert r.returncode == 0 and out[:2] == ["motor a: 50", "servo: 90"], r.stdout + r.stderr
    assert out[2] == "status:" and "  radio: boot mode wifi, active wifi, wifi connected, IP 127.0.0.1" in out
    sim_log = (checkout / "sim.log").read_text()
    assert "HTTP on" in sim_log and "Traceback" not in sim_log and "never awaited" not in sim_log, sim_log

    # the deploy tool's dry run, as written, with nothing activated
    r = subprocess.run(["bash", "-c", cmds["deploy-dry"]], cwd=checkout, env=newcomer_env(), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and "# dry run: nothing was changed" in r.stdout, r.stdout + r.stderr
    assert "$ .venv/bin/python -m mpremote " in r.stdout

    # the virtual servo bus: a link a Feetech tool can open
    bus = Running(cmds["stbus"], checkout, "/dev/")
    try:
        assert os.path.islink(checkout / "stbus")
    finally:
        bus.stop()


# Console examples that are right to refuse on a fresh simulator, and why.
REFUSED_WHEN_NEW = {
    "ota rollback": "nothing to roll back to before an update over the air (tests/test_ota_sim.py rolls one back)",
}


def console_examples():
    # The serial console table's example column: (example, its answer text).
    text = open(README).read()
    table = text[text.index("| command | example | answer |"):]
    table = table[:table.index("\n\n")]
    rows = []
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        m = re.match(r"^`([^`]+)`$", cells[1])
        if m:
            rows.append((m.group(1).replace("\\|", "|"), cells[2]))
    return rows


def test_walk_the_console_examples_in_order(tmp_path):
    # Every example of the console table, typed in the order written into a
    # simulator of each build, answers without an error, except the rows
    # whose answer is one. An unknown command after each marks where its
    # answer ends; after one that reboots, the next waits for the new boot,
    # as someone at a terminal would.
    rows = console_examples()
    assert len(rows) > 20 and rows[0][0] == "help st"
    mark = "error: unknown command '--walk--' (try help)"
    # The commands the README says answer with a block (a script reading one
    # line per command must know them); every other answers with one line.
    text = open(README).read()
    said = re.search(r"Every command answers with one line.*?\((.*?) answer with a block", text, re.S)
    blocks = re.findall(r"`([^`]+)`", said.group(1)) if said else []
    for motors in ("four", "two"):
        sim = Sim(tmp_path / motors, "--motors", motors)
        bad = []
        try:
            for ex, answer in rows:
                n = len(sim.answers())
                boots = sim.log().count("esp32motor %s (" % VERSION)
                sim.p.stdin.write(("%s\n--walk--\n" % ex).encode())
                sim.p.stdin.flush()
                end = time.time() + 30
                while mark not in sim.answers()[n:]:
                    assert time.time() < end, (ex, sim.log()[-2000:])
                    time.sleep(0.02)
                got = sim.answers()[n:]
                got = got[:got.index(mark)]
                if "rebooting" in " ".join(got):
                    end = time.time() + 30
                    while sim.log().count("esp32motor %s (" % VERSION) == boots or not (
                            "HTTP on" in sim.log().rsplit("esp32motor", 1)[1] or
                            "radio: BLE" in sim.log().rsplit("esp32motor", 1)[1]):
                        assert time.time() < end, (ex, sim.log()[-2000:])
                        time.sleep(0.05)
                wants_error = (answer.startswith("`error") or ex in REFUSED_WHEN_NEW
                               or (motors == "two" and ex.startswith(("mc", "md"))))
                if not got or got[0].startswith("error:") != wants_error:
                    bad.append((ex, got))
                if len(got) > 1 and not any(ex == b or ex.startswith(b + " ") for b in blocks):
                    bad.append((ex, "%d lines, and the README names no block for it" % len(got)))
        finally:
            log = sim.stop()
        assert not bad, "%s_motor: console examples that fail in order: %r" % (motors, bad)
        assert "Traceback" not in log, log


def test_the_readme_states_the_servo_ranges_the_command_layer_takes():
    # Every "acceleration 0-N" the README states is the bound the command
    # layer keeps: N passes, N + 1 is refused.
    from esp32motor.commands.st import _speed_acc
    from esp32motor.errors import CommandError

    text = open(README).read()
    accs = set(re.findall(r"acceleration 0[-–](\d+)", text))
    assert accs, "the README states no acceleration range"
    for n in accs:
        assert _speed_acc(None, n)[1] == int(n)
        with pytest.raises(CommandError):
            _speed_acc(None, str(int(n) + 1))
