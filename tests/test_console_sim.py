# The simulator's serial console end to end: commands piped into tools/sim.py
# (one answer line each, log on stderr) with the resulting state read back
# over HTTP, and a terminal (pty) session with echo, prompt and history.
import fcntl
import json
import os
import pty
import queue
import select
import signal
import subprocess
import termios
import threading
import time
import urllib.request

import pytest

from support.sim_proc import ROOT, free_port, sim_command


def get(port, path, timeout=10.0):
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen("http://127.0.0.1:%d%s" % (port, path), timeout=2) as r:
                return json.loads(r.read())
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


class PipedSim:
    def __init__(self, tmp_path, runtime, *args):
        self.port = free_port()
        self.state_dir = str(tmp_path / "state")
        self.p = subprocess.Popen(
            sim_command(runtime, "--state-dir", self.state_dir, "--http-port", str(self.port), *args),
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
        self.lines = queue.Queue()
        self.err = []
        threading.Thread(target=self._pump, args=(self.p.stdout, self.lines.put), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.p.stderr, self.err.append), daemon=True).start()

    @staticmethod
    def _pump(stream, put):
        for raw in iter(stream.readline, b""):
            put(raw.decode("utf-8", "replace").rstrip("\n"))

    def send(self, data):
        self.p.stdin.write(data if isinstance(data, bytes) else data.encode())
        self.p.stdin.flush()

    def answer(self, timeout=15.0):
        return self.lines.get(timeout=timeout)

    def ask(self, line, n=1):
        self.send(line + "\n")
        return [self.answer() for _ in range(n)]

    def logged(self, text, timeout=10.0):
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.err):
            assert time.monotonic() < deadline, "not logged: %r in %r" % (text, self.err)
            time.sleep(0.05)

    def stop(self):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
        return self.p.wait(timeout=15)


@pytest.fixture
def sim(tmp_path, runtime):
    sims = []

    def start(*args):
        s = PipedSim(tmp_path, runtime, *args)
        sims.append(s)
        return s

    yield start
    for s in sims:
        if s.p.poll() is None:
            s.p.kill()
            s.p.wait()


def test_piped_script_answers_and_state_over_http(sim):
    s = sim("--motors", "four")
    script = [
        ("ma 75", "motor a: 75"),
        ("mb -50", "motor b: -50"),
        ("mc 1.5", "error: Power must be between -100 and 100 (usage: mc <power>)"),
        ("md --5", "error: Power must be between -100 and 100 (usage: md <power>)"),
        ("m", "error: missing argument (usage: m <power>)"),
        ("servo 90", "servo: 90"),
        ("servo 181", "error: Angle must be between 0 and 180 (usage: servo <angle>)"),
        ("bogus 1", "error: unknown command 'bogus' (try help)"),
        ("wifi MyNet secret123", "wifi: credentials saved for 'MyNet'; wi connects"),
        ("config", "config: four_motor, 4 motors (a, b, c, d)"),
    ]
    for line, want in script:
        assert s.ask(line) == [want], line
    # CRLF, a blank line, garbage and an overlong line in one write
    s.send(b"mb +7\r\n\n\xff\xfe\x00\x1b\n" + b"z" * 300 + b"\r\nmb 007\r")
    assert [s.answer() for _ in range(4)] == [
        "motor b: 7", "error: line is not valid UTF-8 text",
        "error: line longer than 256 bytes, discarded", "motor b: 7"]
    s.send("help\n")
    help_lines = [s.answer()]
    while not help_lines[-1].startswith("  screen"):  # the simulator's own command, listed last
        help_lines.append(s.answer())
    assert help_lines[0] == "commands:" and "  st <id> state" in "\n".join(help_lines)
    # help, get and version are released after their line: the next loads them again
    s.send("help\n")
    assert [s.answer() for _ in help_lines] == help_lines
    got = s.ask("get motor_timeout_ms")
    assert got[0].startswith("motor_timeout_ms = ") and s.ask("get motor_timeout_ms") == got
    got = s.ask("version")
    assert got[0].startswith("version: esp32motor ") and s.ask("version") == got

    state = get(s.port, "/state")
    assert state["motors"] == {"a": 75, "b": 7, "c": 0, "d": 0}
    assert state["servo"] == {"angle": 90}
    assert get(s.port, "/config")["motor_count"] == 4
    with open(os.path.join(s.state_dir, "settings.json")) as f:
        saved = json.load(f)
    assert (saved["wifi_ssid"], saved["wifi_password"]) == ("MyNet", "secret123")

    status = s.ask("status", 9)
    assert status[0] == "status:"
    assert "  radio: boot mode wifi, active wifi, wifi connected, IP 127.0.0.1" in status
    assert "  motors: a=75 b=7 c=0 d=0" in status

    # end of input closes only the console
    s.p.stdin.close()
    s.logged("console: input closed")
    assert get(s.port, "/health") == {"healthy": True}
    assert s.stop() == 0
    s.logged("simulator stopped, motors off")
    assert s.lines.empty()
    assert not any("secret123" in line for line in s.err)


def test_piped_two_motor_build(sim):
    s = sim("--motors", "two", "--battery-mv", "11720")
    get(s.port, "/health")  # up, the battery read once
    assert s.ask("mc 5") == ["error: Motor 'c' is not available in the two_motor build (motors: a, b) (usage: mc <power>)"]
    assert s.ask("md") == ["error: Motor 'd' is not available in the two_motor build (motors: a, b) (usage: md <power>)"]
    assert s.ask("m -30") == ["motors: a=-30 b=-30"]
    assert s.ask("battery") == ["battery: 11.72 V (11720 mV), 57%"]
    assert get(s.port, "/state")["motors"] == {"a": -30, "b": -30}
    assert s.stop() == 0


def test_reboot_keeps_the_console(sim):
    s = sim()
    assert s.ask("ma 20") == ["motor a: 20"]
    assert s.ask("reboot") == ["rebooting"]
    s.logged("motors stopped: reboot")
    assert s.ask("config") == ["config: four_motor, 4 motors (a, b, c, d)"]  # the new app answers
    assert get(s.port, "/state")["motors"]["a"] == 0
    assert s.stop() == 0


def _own_terminal():
    # The pty becomes the child's controlling terminal, so Ctrl-C is SIGINT.
    os.setsid()
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


class PtySim:
    def __init__(self, tmp_path, runtime):
        self.port = free_port()
        self.master, slave = pty.openpty()
        self.slave = slave
        self.p = subprocess.Popen(
            sim_command(runtime, "--state-dir", str(tmp_path / "state"), "--http-port", str(self.port)),
            stdin=slave, stdout=slave, stderr=subprocess.DEVNULL, cwd=ROOT, preexec_fn=_own_terminal)
        self.out = b""

    def type(self, data):
        os.write(self.master, data)

    def expect(self, data, timeout=15.0):
        deadline = time.monotonic() + timeout
        while data not in self.out:
            left = deadline - time.monotonic()
            assert left > 0, "never saw %r in %r" % (data, self.out)
            if select.select([self.master], [], [], min(left, 0.2))[0]:
                try:
                    self.out += os.read(self.master, 4096)
                except OSError:
                    break
        assert data in self.out, (data, self.out)
        i = self.out.index(data) + len(data)
        seen, self.out = self.out[:i], self.out[i:]
        return seen

    def close(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()
        os.close(self.master)
        os.close(self.slave)


def test_terminal_session(tmp_path, runtime):
    t = PtySim(tmp_path, runtime)
    try:
        t.expect(b"console ready, type help\r\n")
        t.expect(b"HTTP on http://127.0.0.1:%d/" % t.port)
        t.type(b"mx\x7fa 5\r")
        seen = t.expect(b"motor a: 5\r\n> ")
        assert b"mx\x08 \x08a 5\r\n" in seen  # echo and backspace
        t.type(b"wifi Home pw123\r")
        seen = t.expect(b"wifi: credentials saved for 'Home'; wi connects\r\n> ")
        assert b"wifi Home *****\r\n" in seen and b"pw123" not in seen
        t.type(b"\x1b[A")  # the wifi line is not in the history
        t.expect(b"\r\x1b[K> ma 5")
        t.type(b"\r")
        t.expect(b"motor a: 5\r\n> ")
        assert get(t.port, "/state")["motors"]["a"] == 5
        t.type(b"mb 9")
        t.expect(b"mb 9")
        t.type(b"\x03")  # Ctrl-C: the terminal's interrupt stops the simulator
        t.expect(b"simulator stopped, motors off")
        assert t.p.wait(timeout=15) == 0
        attrs = termios.tcgetattr(t.slave)
        assert attrs[3] & termios.ECHO and attrs[3] & termios.ICANON  # terminal restored
    finally:
        t.close()


def test_terminal_after_idle_is_the_same(tmp_path, runtime):
    # The idle console lets its session, verb table and st verbs go (the
    # pure tests check sys.modules) and loads them with the next key: the
    # same keys echo, edit, recall and answer the same, the simulator's own
    # verb is still there, and the banner is not printed again.
    from esp32motor.console.session import IDLE_MS

    # Up recalls the last line (version), erased for help; a line edited;
    # Up again; a masked password, not recalled
    keys = (b"\x1b[A" + b"\x7f" * 7 + b"help screen\r" + b"mx\x7fb 6\r\x1b[A\r"
            + b"wifi Home pw123\r\x1b[A\r" + b"st 1 ping\rversion\r")

    def typed():
        t.type(keys)
        return t.expect(b"version: esp32motor ") + t.expect(b"\r\n> ")

    t = PtySim(tmp_path, runtime)
    try:
        t.expect(b"HTTP on http://127.0.0.1:%d/" % t.port)
        t.type(b"version\r")
        t.expect(b"version: esp32motor ")
        t.expect(b"\r\n> ")
        before = typed()
        assert before.startswith(b"\r\x1b[K> version" + b"\x08 \x08" * 7 + b"help screen\r\n"
                                 b"screen  the simulated OLED's screen (simulator only)\r\n> ")
        assert b"mx\x08 \x08b 6\r\nmotor b: 6\r\n> \r\x1b[K> mb 6\r\nmotor b: 6\r\n" in before
        assert b"wifi Home *****\r\n" in before and b"pw123" not in before
        assert b"\r\x1b[K> mb 6\r\nmotor b: 6\r\n> st 1 ping\r\nst 1: ok\r\n> version\r\n" in before
        time.sleep(IDLE_MS / 1000 + 1.5)
        assert typed() == before
        t.type(b"\x03")
        t.expect(b"simulator stopped, motors off")
        assert t.p.wait(timeout=15) == 0
    finally:
        t.close()


def test_script_with_exit_at_eof(tmp_path, runtime):
    r = subprocess.run(
        sim_command(runtime, "--state-dir", str(tmp_path / "state"), "--http-port", str(free_port()), "--exit-at-eof"),
        input=b"ma 5\n\nconfig\nservo -1\n", capture_output=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.decode().splitlines() == [
        "motor a: 5", "config: four_motor, 4 motors (a, b, c, d)",
        "error: Angle must be between 0 and 180 (usage: servo <angle>)"]
    assert b"motors stopped: terminated" in r.stderr
    # the simulator stops at the end of input: no line says the others keep running
    assert b"other interfaces keep running" not in r.stderr, r.stderr


def test_readme_piped_script_runs_after_boot_and_leaves_no_coroutine(tmp_path, runtime):
    # The README's example on a two_motor build: the lines arrive before the
    # board has booted and run once it is up (WiFi and HTTP, the ST3215 scan,
    # the battery read); un-awaited coroutines are errors in this process.
    r = subprocess.run(
        sim_command(runtime, "--state-dir", str(tmp_path / "state"), "--http-port", str(free_port()),
                    "--exit-at-eof", "--motors", "two"),
        input=b"ma 50\nservo 90\nstatus\n", capture_output=True, timeout=60, cwd=ROOT)
    err = r.stderr.decode()
    assert r.returncode == 0, err
    out = r.stdout.decode().splitlines()
    assert out[:2] == ["motor a: 50", "servo: 90"]
    assert "  radio: boot mode wifi, active wifi, wifi connected, IP 127.0.0.1" in out
    assert "  battery: 11.72 V (11720 mV), 57%" in out
    assert "  st3215: ids 1 2 3, bus Python" in out
    assert "never awaited" not in err and "RuntimeWarning" not in err and "Traceback" not in err
    assert err.index("HTTP on http://") < err.index("motors stopped: terminated")


def test_lines_typed_during_boot_wait_for_the_fallback(tmp_path, runtime):
    # No IP: the console runs the line once BLE has taken over (10 s).
    r = subprocess.run(
        sim_command(runtime, "--state-dir", str(tmp_path / "state"), "--http-port", str(free_port()),
                    "--exit-at-eof", "--wifi-fail"),
        input=b"status\n", capture_output=True, timeout=60, cwd=ROOT)
    assert "  radio: boot mode wifi, active ble-fallback, wifi failed" in r.stdout.decode().splitlines()


def test_screen_draws_the_simulated_oled(tmp_path, runtime):
    # What the SSD1306 shows, 16 x 8 characters, as the display task drew it.
    r = subprocess.run(
        sim_command(runtime, "--state-dir", str(tmp_path / "state"), "--http-port", str(free_port()),
                    "--exit-at-eof", "--motors", "two", "--battery-mv", "9400"),
        input=b"ma 30\nservo 45\nscreen\nscreen now\n", capture_output=True, timeout=60, cwd=ROOT)
    out = r.stdout.decode().splitlines()
    i = out.index("screen:")
    frame = out[i + 1:i + 11]
    assert frame[0] == frame[-1] == "+" + "-" * 16 + "+"
    rows = [line[1:-1] for line in frame[1:-1]]
    assert all(len(line) == 18 and line[0] == line[-1] == "|" for line in frame[1:-1])
    from esp32motor import VERSION

    assert rows[:6] == ["ESP32 Motor     ", "WiFi 127.0.0.1  ", ("v" + VERSION).ljust(16), "Bat 9.40V 1%    ",
                        "A  30 B   0     ", "Servo 45        "]
    assert out[i + 11] == "error: too many arguments (usage: screen)"
