# MQTT against a real mosquitto on loopback: the simulator (a subprocess,
# or the same app in-process where a test reads the pins) driven by a
# paho-mqtt client, beside HTTP requests that must do exactly the same.
import asyncio
import copy
import json
import re
import socket
import threading
import time
import urllib.error
import urllib.request
import uuid

import pytest

from esp32motor.app import App
from esp32motor.settings import Settings
from support.mqtt_broker import Broker, Watcher, retained
from support.sim_proc import Sim, free_port
from simulator.board import SimBoard


def mqtt_settings(broker, **extra):
    q = {"mqtt_host": "127.0.0.1", "mqtt_port": str(broker.port)}
    q.update(extra)
    return "/settings?" + "&".join("%s=%s" % kv for kv in q.items())


def connect_sim(sim, broker, **extra):
    # Points the simulator at the broker over HTTP (no reboot) -> its base topic.
    status, body = sim.get(mqtt_settings(broker, **extra))
    assert status == 200, body
    sim.wait_for("mqtt: connected to 127.0.0.1:%d" % broker.port)
    end = time.time() + 10
    while time.time() < end:  # the whole line: the log arrives in pieces
        found = re.findall(r"mqtt: connected to 127\.0\.0\.1:%d as \S+, topics under (\S+)/\n" % broker.port, sim.log())
        if found:
            return found[-1]
        time.sleep(0.02)
    raise AssertionError(sim.log())


@pytest.fixture
def broker(tmp_path):
    b = Broker(tmp_path / "broker")
    yield b
    b.stop()


@pytest.fixture
def online(tmp_path, broker, runtime):
    # online(*sim_args, **settings) -> (sim, watcher, base): a simulator that
    # reported online on the broker, and a client watching everything.
    made = []

    def start(*args, **settings):
        sim = Sim(tmp_path / ("sim%d" % len(made)), *args, runtime=runtime)
        w = Watcher(broker)
        made.append((sim, w))
        base = connect_sim(sim, broker, **settings)
        w.wait(base + "/status", lambda p: p == "online")
        return sim, w, base

    yield start
    for sim, w in made:
        w.close()
        sim.stop()


# --- the app in-process, for the pins ------------------------------------
class InProcess:
    # App on a SimBoard in a thread of its own (real clock, real sockets).
    def __init__(self, folder, settings, motor_mode="four_motor"):
        folder.mkdir()
        self.board = b = SimBoard(str(folder), motor_mode=motor_mode, http_port=free_port())
        b.factory_settings = {"radio_mode": "wifi", "wifi_ssid": "simulated"}
        Settings(str(folder)).update(settings)
        self.lines = []
        self.app = App(b, log=self.lines.append)
        self.loop = None
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        async def main():
            self.loop = asyncio.get_running_loop()
            await self.app.run()

        try:
            asyncio.run(main())
        finally:
            self.app.shutdown()

    def wait_log(self, text, timeout=20):
        end = time.time() + timeout
        while time.time() < end:
            for ln in list(self.lines):
                if text in ln:
                    return ln
            time.sleep(0.02)
        raise AssertionError("%r not in %s" % (text, self.lines))

    def http(self, path):
        try:
            with urllib.request.urlopen("http://127.0.0.1:%d%s" % (self.board.http_port, path), timeout=10) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    def pins(self):
        # the pins and the number of motor-bank writes, copied at this moment
        done = threading.Event()
        out = []

        def take():
            out.append((copy.deepcopy(self.board.pins.state), self.board.bank.applied))
            done.set()

        self.loop.call_soon_threadsafe(take)
        assert done.wait(5)
        return out[0]

    def stop(self):
        if self.loop:
            self.loop.call_soon_threadsafe(self.app.stop, "shutdown")
        self.t.join(10)


@pytest.fixture
def inproc(tmp_path, broker):
    made = []

    def start(motor_mode="four_motor", **settings):
        s = {"mqtt_host": "127.0.0.1", "mqtt_port": broker.port}
        s.update(settings)
        p = InProcess(tmp_path / ("board%d" % len(made)), s, motor_mode)
        made.append(p)
        line = p.wait_log("mqtt: connected to 127.0.0.1:%d" % broker.port)
        p.base = re.findall(r"topics under (\S+)/$", line)[0]
        return p

    yield start
    for p in made:
        p.stop()


ZERO = "/motors?a=0&b=0&c=0&d=0"


def steady(state):
    # /state without what changes by itself (clock, heap, bus counters and rate)
    s = copy.deepcopy(state)
    for k in ("uptime_ms", "free_heap"):
        s.pop(k)
    for k in ("errors", "poll"):
        s["st"].pop(k, None)
    return s


def test_a_command_moves_the_pins_exactly_as_the_same_http_request(inproc, broker):
    b = inproc()
    w = Watcher(broker, (b.base + "/#",))
    try:
        cases = [
            ("/motors?a=50&b=-30", "motors", '{"a": 50, "b": -30}'),
            ("/motors?c=%2B5", "motors", '{"c": "+5"}'),
            ("/motor/c/-70", "motor/c", "-70"),
            ("/motor/a/100", "motor/a", "100"),
            ("/servo/45", "servo", "45"),
            ("/servo/180", "servo", "180"),
        ]
        for path, verb, payload in cases:
            b.http(ZERO)
            b.http("/servo/90")
            rest, _ = b.pins()
            status, http_body = b.http(path)
            assert status == 200, http_body
            http_pins, http_n = b.pins()
            assert http_pins != rest, path
            b.http(ZERO)
            b.http("/servo/90")
            assert b.pins()[0] == rest
            _, n0 = b.pins()
            reply = w.ask(b.base, verb, payload)
            mqtt_pins, n1 = b.pins()
            assert reply == http_body, (path, reply)
            assert mqtt_pins == http_pins, path  # every pin: duty, direction, STBY, pulse
            if "servo" not in path:
                assert n1 - n0 == 1  # one write for all the motors, as over HTTP
        # the stop button: every motor at 0 in one write, as /motors with every motor 0
        b.http("/motors?a=40&b=40&c=40&d=40")
        reply = w.ask(b.base, "stop", "PRESS")
        assert reply == {"a": 0, "b": 0, "c": 0, "d": 0}
        pins = b.pins()[0]
        assert all(pins[pwm]["duty_u16"] == 0 for pwm, _, _ in b.board.bank.channels)
    finally:
        w.close()


def test_invalid_commands_change_nothing_and_publish_https_error(inproc, broker):
    # A retained command, waiting on the broker before the board comes:
    # it would move a motor at every reconnect, so it is refused.
    w = Watcher(broker, ("robots/r1/#",))
    w.send("robots/r1/set/motor/a", "90", retain=True)
    b = inproc(motor_mode="two_motor", mqtt_base="robots/r1")
    try:
        assert json.loads(w.wait("robots/r1/reply")) == {
            "error": "Retained commands are ignored: publish robots/r1/set/motor/a without retain"}
        assert b.http("/state")[1]["motors"] == {"a": 0, "b": 0}
        w.send("robots/r1/set/motor/a", "", retain=True)  # clears it (and is refused: no power)
        w.wait("robots/r1/reply", lambda p: "Power" in p)
        b.http("/motors?a=20&b=-20")
        b.http("/servo/30")
        cases = [  # (verb, payload, the same request over HTTP)
            ("motor/c", "5", "/motor/c/5"),
            ("motor/x", "5", "/motor/x/5"),
            ("motor/a", "101", "/motor/a/101"),
            ("motor/a", "1.5", "/motor/a/1.5"),
            ("motor/a", "", "/motor/a?power="),
            ("servo", "181", "/servo/181"),
            ("servo", "-1", "/servo/-1"),
            ("motors", '{"a": 500}', "/motors?a=500"),
            ("motors", '{"a": 50, "b": "abc"}', "/motors?a=50&b=abc"),
        ]
        state0, pins0 = b.http("/state")[1], b.pins()[0]
        for verb, payload, path in cases:
            status, http_body = b.http(path)
            assert status == 400, path
            assert w.ask(b.base, verb, payload) == http_body, verb
        # a heartbeat's timeout out of range, from the client in control (HTTP, then MQTT)
        status, http_body = b.http("/heartbeat?timeout_ms=999999999")
        assert status == 400
        assert w.ask(b.base, "motor/a", "20") == {"motor": "a", "power": 20}  # MQTT takes control, same power
        assert w.ask(b.base, "heartbeat", '{"timeout_ms": 999999999}') == http_body
        # errors of MQTT's own: the payload's shape, the topic, a retained command
        assert w.ask(b.base, "motors", "50") == {"error": 'set/motors takes a JSON object of powers, e.g. {"a": 50}'}
        assert w.ask(b.base, "motors", "{nope") == {"error": 'set/motors takes a JSON object of powers, e.g. {"a": 50}'}
        assert w.ask(b.base, "jump", "1") == {
            "error": "Unknown command topic 'jump' (set/motors, set/motor/<id>, set/servo, set/stop, set/heartbeat)"}
        assert w.ask(b.base, "motor/a", b"\xff\xfe") == {"error": "Payload must be UTF-8"}
        state1, pins1 = b.http("/state")[1], b.pins()[0]
        assert steady(state1) == steady(state0) and pins1 == pins0
    finally:
        w.close()


def test_a_wifi_drop_ends_the_session_and_the_board_comes_back(inproc, broker):
    b = inproc()
    w = Watcher(broker, (b.base + "/#",))
    try:
        w.wait(b.base + "/status", lambda p: p == "online")
        assert w.ask(b.base, "motor/a", "35") == {"motor": "a", "power": 35}
        w.clear()
        b.loop.call_soon_threadsafe(setattr, b.board.wlan_obj, "dropped", True)  # the station loses the AP
        b.wait_log("mqtt: 127.0.0.1:%d lost with WiFi" % broker.port)
        assert w.wait(b.base + "/status", timeout=10) == "offline"  # the will: no clean goodbye
        assert b.http("/state")[1]["motors"]["a"] == 0  # MQTT held control: it stopped
        assert b.http("/state")[1]["last_stop"] == "mqtt disconnect"
        # the radio manager asks the station again (every 10 s); then MQTT is back by itself
        w.wait(b.base + "/status", lambda p: p == "online", timeout=40)
        assert w.ask(b.base, "motor/b", "-10") == {"motor": "b", "power": -10}
    finally:
        w.close()


# --- the simulator as a subprocess ---------------------------------------------
def test_discovery_state_and_stable_ids(tmp_path, broker, runtime):
    sim = Sim(tmp_path / "sim", "--motors", "two", runtime=runtime)
    w = Watcher(broker)
    try:
        base = connect_sim(sim, broker)
        # "connected" is logged before the board publishes: read what the
        # broker holds once the state (the last of them) has arrived
        w.wait(base + "/state")
        held = retained(broker)
        assert held[base + "/status"] == "online"
        state = json.loads(held[base + "/state"])
        http_state = sim.get("/state")[1]
        assert steady(state) == steady(http_state)
        configs = {t: json.loads(p) for t, p in held.items() if t.startswith("homeassistant/")}
        by_kind = {}
        for topic, c in configs.items():
            prefix, component, node, obj, last = topic.split("/")
            assert (prefix, last) == ("homeassistant", "config")
            assert re.fullmatch(r"[a-zA-Z0-9_-]+", node) and re.fullmatch(r"[a-zA-Z0-9_-]+", obj)
            # the keys every discovered entity needs, and the device they share
            assert c["unique_id"] == node + "_" + obj
            assert c["availability_topic"] == base + "/status"
            assert c["device"]["identifiers"] == [node] and c["device"]["name"]
            assert {"number": "command_topic", "button": "command_topic", "sensor": "state_topic"}[component] in c
            if "state_topic" in c:
                assert c["state_topic"] == base + "/state"
                for path in re.findall(r"value_json\.([\w.]+)", c["value_template"]):
                    v = state
                    for part in path.split("."):
                        v = v[part]  # every field a template reads is in the state
            if component == "number":
                assert c["min"] < c["max"] and c["step"] == 1
                assert c["command_topic"].startswith(base + "/set/")
            by_kind.setdefault(component, set()).add(obj)
        assert by_kind == {
            "number": {"motor_a", "motor_b", "servo"},
            "button": {"stop"},
            "sensor": {"battery_voltage", "battery_percentage", "radio_mode", "ip", "servo_count", "last_stop"},
        }
        numbers = {c["unique_id"].rsplit("_", 2)[-1]: c for c in configs.values() if "min" in c}
        assert (numbers["a"]["min"], numbers["a"]["max"]) == (-100, 100)
        assert (numbers["servo"]["min"], numbers["servo"]["max"]) == (0, 180)
        assert {c["entity_category"] for c in configs.values() if c.get("entity_category")} == {"diagnostic"}
        ids = sorted(c["unique_id"] for c in configs.values())
        # a reboot: the same ids (the chip id, not a random one)
        sim.stop()
        for t in list(configs):
            w.send(t, "", retain=True)  # forget them, so the next are new
        w.clear()
        sim = Sim(tmp_path / "sim", "--motors", "two", runtime=runtime)
        sim.wait_for("mqtt: connected to 127.0.0.1:%d" % broker.port)
        w.wait(base + "/state")
        again = {t: json.loads(p) for t, p in retained(broker, "homeassistant/#").items()}
        assert sorted(c["unique_id"] for c in again.values()) == ids
    finally:
        w.close()
        sim.stop()


def test_state_follows_changes_and_settings_apply_without_reboot(online, broker):
    sim, w, base = online(mqtt_discovery="0")
    sim.get("/motor/b/-25")  # a change over HTTP shows on MQTT
    w.wait(base + "/state", lambda p: json.loads(p)["motors"]["b"] == -25)
    assert not [t for t, _, _ in w.all() if t.startswith("homeassistant/")]  # discovery off
    # a new base topic: the old one says offline, the new one online
    sim.get("/settings?mqtt_base=robots/left")
    sim.wait_for("topics under robots/left/")
    w.wait("robots/left/status", lambda p: p == "online")
    held = retained(broker)
    assert held[base + "/status"] == "offline" and held["robots/left/status"] == "online"
    assert w.ask("robots/left", "motor/a", "12") == {"motor": "a", "power": 12}
    # no broker: off, and says so
    sim.get("/settings?mqtt_host=")
    w.wait("robots/left/status", lambda p: p == "offline")
    assert sim.get("/settings")[1]["mqtt_host"] == ""


def test_broker_restart_reconnects_and_no_motor_runs_unwatched(online, broker):
    sim, w, base = online()
    assert w.ask(base, "motors", '{"a": 60, "b": 60}') == {"a": 60, "b": 60, "c": None, "d": None}
    broker.kill()
    t0 = time.time()
    sim.wait_for("motors stopped: mqtt disconnect", timeout=10)
    stopped_s = time.time() - t0
    s = sim.get("/state")[1]
    assert s["motors"] == {"a": 0, "b": 0, "c": 0, "d": 0} and s["last_stop"] == "mqtt disconnect"
    assert sim.get("/health")[1] == {"healthy": True}  # HTTP kept serving meanwhile
    time.sleep(2)
    broker.start()  # no persistence: it holds nothing until the board republishes
    t1 = time.time()
    w2 = Watcher(broker)
    try:
        w2.wait(base + "/status", lambda p: p == "online", timeout=40)
        state = json.loads(w2.wait(base + "/state", timeout=10))
        back_s = time.time() - t1
        assert state["last_stop"] == "mqtt disconnect" and state["motors"]["a"] == 0
        assert w2.ask(base, "motor/d", "-5") == {"motor": "d", "power": -5}
    finally:
        w2.close()
    print("stopped %.2f s after the broker died, back %.2f s after it restarted" % (stopped_s, back_s))
    assert back_s < 35  # the backoff doubles from 1 s up to 60 s: the 4th try is due by then


def test_the_last_will_marks_a_killed_board_offline(online, broker):
    sim, w, base = online()
    w.clear()
    sim.kill()  # SIGKILL: no chance to say goodbye, the broker sends the will
    assert w.wait(base + "/status", timeout=10) == "offline"
    assert retained(broker)[base + "/status"] == "offline"


def test_the_password_is_never_shown(tmp_path, runtime):
    secret = "pw-" + uuid.uuid4().hex
    broker = Broker(tmp_path / "broker", users={"robot": secret, "reader": "r"})
    sim = None
    seen = []
    try:
        sim = Sim(tmp_path / "sim", runtime=runtime)
        # a wrong password is refused (so the right one below is really sent)
        sim.get(mqtt_settings(broker, mqtt_user="robot", mqtt_password="wrong"))
        sim.wait_for("broker refused: not authorized")  # mosquitto 2 answers a wrong password so
        status, body = sim.get("/settings?mqtt_password=" + secret)
        seen.append(json.dumps(body))
        sim.wait_for("mqtt: connected to 127.0.0.1:%d" % broker.port)
        for path in ("/settings", "/state", "/", "/settings?mqtt_password=" + secret):
            seen.append(json.dumps(sim.get(path)[1]))
        for line in ("get", "get mqtt_password", "status"):
            seen.append(sim.say(line))
        held = retained(broker, user="reader", password="r")
        assert any(t.endswith("/status") and p == "online" for t, p in held.items())
        seen.extend(held.values())
        seen.append(sim.stop())
        assert "********" in seen[0]
        for text in seen:
            assert secret not in text
    finally:
        if sim is not None:
            sim.stop()
        broker.stop()


def test_three_boards_on_one_broker_are_found_and_driven_apart(tmp_path, broker, runtime):
    sims = []
    w = Watcher(broker)
    try:
        for i in range(3):
            sims.append(Sim(tmp_path / ("sim%d" % i), runtime=runtime))
        bases = [connect_sim(s, broker) for s in sims]
        assert len(set(bases)) == 3
        for base in bases:
            w.wait(base + "/state")  # published after its status and configs
        configs = [json.loads(p) for t, p in retained(broker, "homeassistant/#").items()]
        per_device = {}
        for c in configs:
            per_device.setdefault(c["device"]["identifiers"][0], []).append(c["unique_id"])
        # three devices, each with all its entities: 4 motors, servo, stop, 4 diagnostics
        assert sorted(len(v) for v in per_device.values()) == [10, 10, 10]
        assert len({u for v in per_device.values() for u in v}) == 30
        for i, base in enumerate(bases):
            assert w.ask(base, "motor/a", str(10 * (i + 1))) == {"motor": "a", "power": 10 * (i + 1)}
        assert [s.get("/state")[1]["motors"]["a"] for s in sims] == [10, 20, 30]
        w.ask(bases[1], "stop", "")
        assert [s.get("/state")[1]["motors"]["a"] for s in sims] == [10, 0, 30]
    finally:
        w.close()
        for s in sims:
            s.stop()


def test_heartbeat_lease_stops_the_motors_when_mqtt_goes_quiet(online):
    # a 3 s lease renewed every 0.25 s plus a round trip through the broker (a
    # 1 s lease left a loaded host 0.75 s for each round trip)
    sim, w, base = online()
    assert w.ask(base, "heartbeat", '{"timeout_ms": 3000}') == {"ok": True, "timeout_ms": 3000}
    w.ask(base, "motors", '{"a": 30}')
    for _ in range(14):  # heartbeats keep it driving, for longer than the lease
        time.sleep(0.25)
        assert w.ask(base, "heartbeat", "") == {"ok": True, "timeout_ms": 3000}
    assert sim.get("/state")[1]["motors"]["a"] == 30
    sim.wait_for("motors stopped: timeout", timeout=15)  # then it went quiet
    assert sim.get("/state")[1]["last_stop"] == "timeout"


def test_a_command_flood_starves_neither_http_nor_the_safety_check(online):
    sim, w, base = online(motor_timeout_ms="600")
    sim.get("/motors?a=70")  # over HTTP, and no heartbeat follows
    t0 = time.time()
    worst = 0.0
    stopped_at = None
    flood = threading.Thread(target=lambda: [w.c.publish(base + "/set/servo", str(i % 181)) for i in range(5000)])
    flood.start()
    while flood.is_alive() or time.time() - t0 < 1.5:
        t = time.time()
        assert sim.get("/health")[1] == {"healthy": True}
        worst = max(worst, time.time() - t)
        if stopped_at is None and "motors stopped: timeout" in sim.log():
            stopped_at = time.time() - t0
        time.sleep(0.05)
    flood.join()
    sim.wait_for("motors stopped: timeout", timeout=5)
    if stopped_at is None:
        stopped_at = time.time() - t0
    replies = sum(1 for t, _, _ in w.all() if t == base + "/reply")
    print("flood: %d replies, HTTP worst %.0f ms, timeout stop after %.2f s" % (replies, worst * 1000, stopped_at))
    assert stopped_at < 3.0  # 0.6 s timeout, checked every 100 ms, on a shared machine
    assert worst < 2.0
    assert sim.get("/state")[1]["motors"]["a"] == 0


def test_a_broker_that_hangs_or_refuses_leaves_http_console_and_safety_working(tmp_path, runtime):
    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)  # accepts (the kernel does) and never answers CONNECT
    refused = free_port()
    sim = Sim(tmp_path / "sim", runtime=runtime)
    try:
        for n, port in enumerate((silent.getsockname()[1], refused)):
            sim.get("/settings?motor_timeout_ms=500&mqtt_host=127.0.0.1&mqtt_port=%d" % port)
            sim.get("/motors?b=45")
            t0 = time.time()
            worst = 0.0
            while time.time() - t0 < 7:  # past the 5 s CONNECT timeout and a retry
                t = time.time()
                assert sim.get("/health")[0] == 200
                worst = max(worst, time.time() - t)
                time.sleep(0.05)
            assert sim.say("status") == "status:"  # the console answers
            assert sim.log().count("motors stopped: timeout") == n + 1
            assert worst < 1.0, worst
        log = sim.log()
        assert "mqtt: 127.0.0.1:%d no answer within 5000 ms" % silent.getsockname()[1] in log
        assert "mqtt: 127.0.0.1:%d" % refused in log
    finally:
        sim.stop()
        silent.close()


def test_mqtt_holds_control_like_any_other_client(online, broker):
    sim, w, base = online()
    sim.get("/motors?a=20&client=arm")  # an HTTP program drives: it holds control
    status, http_body = sim.get("/heartbeat?client=other")
    assert status == 409
    assert w.ask(base, "heartbeat", "") == http_body  # the same refusal for MQTT's heartbeat
    assert w.ask(base, "motor/b", "15") == {"motor": "b", "power": 15}  # driving takes control
    assert sim.get("/heartbeat?client=arm")[0] == 409  # now MQTT holds it
    sim.get("/motors?a=25&client=arm")  # and HTTP takes it back
    broker.kill()  # MQTT does not hold control: its broker going away stops nothing
    sim.wait_for("mqtt: disconnected")
    time.sleep(0.3)
    assert sim.get("/state")[1]["motors"] == {"a": 25, "b": 15, "c": 0, "d": 0}
    assert "motors stopped" not in sim.log()


def test_replies_keep_the_api_reference_order(online):
    # MicroPython's dicts keep no order: a reply's keys are written in the
    # order the API reference shows for the same HTTP answer, on both runtimes.
    sim, w, base = online(mqtt_discovery="0")

    def keys(verb, payload):
        return [k for k, _ in w.ask(base, verb, payload, object_pairs_hook=list)]

    assert keys("motors", '{"d": 0, "a": 0}') == ["a", "b", "c", "d"]
    assert keys("motor/c", "0") == ["motor", "power"]
    assert keys("stop", "") == ["a", "b", "c", "d"]
    assert keys("heartbeat", "") == ["ok", "timeout_ms"]  # as the README's reply table shows it


def test_turning_discovery_off_removes_the_device(online, broker):
    sim, w, base = online("--motors", "two")
    w.wait(base + "/state")  # published after the configs
    assert len(retained(broker, "homeassistant/#")) == 10  # 2 motors, servo, stop, 2 battery, 4 diagnostics
    w.clear()
    sim.get("/settings?mqtt_discovery=0")
    sim.wait_for("settings: mqtt_discovery = 0")
    w.wait(base + "/status", lambda p: p == "offline", timeout=20)  # after the empty configs
    w.wait(base + "/status", lambda p: p == "online", timeout=20)  # and back
    assert retained(broker, "homeassistant/#") == {}  # empty retained messages deleted them
