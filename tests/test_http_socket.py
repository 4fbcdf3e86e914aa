# The simulator as a subprocess, driven over real sockets on 127.0.0.1:
# the seed's examples, hostile input, and the WebSocket.
import json

import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from support.http_sim import Sim


@pytest.fixture(scope="module")
def sim(tmp_path_factory, runtime):
    s = Sim(tmp_path_factory.mktemp("sim"), runtime=runtime)
    s.wait_for("st: scan 1-20 found")  # the boot scan: the tests compare /state before and after
    yield s
    s.stop()


def test_listens_with_one_line(sim):
    assert sum(1 for ln in sim.lines if ln.startswith("HTTP on ")) == 1
    assert sim.json("/health") == {"healthy": True}


def test_seed_examples_over_sockets(sim):
    assert sim.json("/config") == {"motor_mode": "four_motor", "motor_count": 4, "motors": ["a", "b", "c", "d"]}
    assert sim.json("/motors?a=75&b=75&c=-50&d=-50") == {"a": 75, "b": 75, "c": -50, "d": -50}
    assert sim.json("/motors?a=60") == {"a": 60, "b": None, "c": None, "d": None}
    assert sim.json("/motor/b/-50") == {"motor": "b", "power": -50}
    assert sim.json("/motor/a?power=80") == {"motor": "a", "power": 80}
    assert sim.json("/servo/90") == {"angle": 90}
    assert sim.json("/servo?angle=45") == {"angle": 45}
    assert sim.json("/servo/181", 400) == {"error": "Angle must be between 0 and 180"}
    assert sim.json("/battery") == {"voltage": "0.00", "voltage_mv": 0, "percentage": 0}
    s = sim.json("/state")
    assert s["motors"] == {"a": 80, "b": -50, "c": -50, "d": -50}
    assert s["servo"] == {"angle": 45}
    assert s["radio"]["active"] == "wifi" and s["radio"]["ip"] == "127.0.0.1"
    sim.json("/motors?a=0&b=0&c=0&d=0")


def test_browser_gets_the_page(sim):
    st, headers, body = sim.get("/", headers={"Accept": "text/html,*/*"})
    assert st == 200 and headers["Content-Type"].startswith("text/html")
    assert body.startswith(b"<!doctype html>") and len(body) < 24 * 1024
    assert sim.get("/ui")[2] == body
    assert json.loads(sim.get("/", headers={"Accept": "*/*"})[2])["status"] == "ok"


HOSTILE = [
    b"GET /" + b"a" * 100000 + b" HTTP/1.1\r\n\r\n",
    b"GET /motors?a=%FF%FE HTTP/1.1\r\n\r\n",
    b"GET /motors?a=%zz HTTP/1.1\r\n\r\n",
    b"GET /motor/a/5 HTTP/1.1\r\n" + b"X-Junk: " + b"j" * 5000 + b"\r\n\r\n",
    b"GET /motor/a/5 HTTP/1.1\r\n" + b"H: v\r\n" * 2000 + b"\r\n",
    b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: -1\r\n\r\n",
    b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: 1000000\r\n\r\n",
    b"GET /motor/a/5 HTTP/1.1\r\nContent-Length: abc\r\n\r\n",
    b"\x00\x01\x02\x03\xff\r\n\r\n",
    b"GET\r\n\r\n",
    b"POST /motor/a/5 HTTP/1.1\r\nContent-Length: 4\r\n\r\nabcd",
    b"HEAD /motor/a/5 HTTP/1.1\r\n\r\n",
    b"OPTIONS /motor/a/5 HTTP/1.1\r\n\r\n",
    b"DELETE /servo/10 HTTP/1.1\r\n\r\n",
    b"GET /motor/a/99999999999999999999999999999999 HTTP/1.1\r\n\r\n",
    b"GET /motor/a/%2B%2B5 HTTP/1.1\r\n\r\n",
    b"GET /servo?angle=1&angle=2 HTTP/1.1\r\n\r\n",
    b"GET /motors?a=1&a=2 HTTP/1.1\r\n\r\n",
    b"GET /motor/../../etc/passwd HTTP/1.1\r\n\r\n",
    b"GET /ui/../../boot.py HTTP/1.1\r\n\r\n",
    b"GET /st/999 HTTP/1.1\r\n\r\n",
    b"GET /st/1/pos/5000 HTTP/1.1\r\n\r\n",
    b"GET /ws HTTP/1.1\r\n\r\n",
]


@pytest.mark.parametrize("data", HOSTILE, ids=lambda d: repr(d[:30]))
def test_hostile_input_is_a_clean_4xx(sim, data):
    before = sim.json("/state")
    out = sim.raw(data)
    head, _, body = out.partition(b"\r\n\r\n")
    status = int(head.split()[1])
    assert 400 <= status < 500, out[:200]
    assert b"Content-Type: application/json" in head
    if not data.startswith(b"HEAD"):
        assert "error" in json.loads(body)
    after = sim.json("/state")
    for key in ("motors", "servo"):
        assert after[key] == before[key]
    # bus counters and temperatures move with telemetry; ids and goals must not
    assert after["st"]["ids"] == before["st"]["ids"]
    pos = lambda s: {k: v.get("position") for k, v in s["st"]["telemetry"].items()}  # noqa: E731
    assert pos(after) == pos(before)


def test_no_traceback_and_still_serving(sim):
    assert sim.p.poll() is None
    assert sim.json("/health") == {"healthy": True}
    text = "\n".join(sim.lines)
    assert "Traceback" not in text and "Error" not in text, text


def test_websocket(sim):
    with connect("ws://127.0.0.1:%d/ws" % sim.port, open_timeout=10) as ws:
        first = json.loads(ws.recv(timeout=5))
        assert first["type"] == "state"
        assert first["state"]["config"]["motor_count"] == 4
        ws.send(json.dumps({"cmd": "motors", "a": 30, "c": -30, "id": 1}))
        got = [json.loads(ws.recv(timeout=5)) for _ in range(2)]
        reply = [m for m in got if m["type"] == "reply"][0]
        assert reply == {"type": "reply", "cmd": "motors", "id": 1, "result": {"a": 30, "b": None, "c": -30, "d": None}}
        push = [m for m in got if m["type"] == "state"][0]
        assert push["state"]["motors"]["a"] == 30
        ws.send(json.dumps({"cmd": "motors", "a": 500}))
        err = json.loads(ws.recv(timeout=5))
        assert err == {"type": "error", "cmd": "motors", "status": 400, "error": "Power must be between -100 and 100"}
        ws.send(json.dumps({"cmd": "heartbeat"}))
        assert json.loads(ws.recv(timeout=5))["type"] == "reply"
        ws.send(b"\xff\xfe")  # a binary frame: RFC 6455 fails the connection (1003)
        with pytest.raises(ConnectionClosed) as e:
            for _ in range(5):
                ws.recv(timeout=5)
        assert e.value.rcvd.code == 1003
    # the motors that socket held stop with it
    assert sim.json("/state")["motors"] == {"a": 0, "b": 0, "c": 0, "d": 0}
    assert sim.json("/state")["last_stop"] == "websocket disconnect"


def test_websocket_replies_keep_the_api_reference_order(sim):
    # a motors reply's result in the order of /motors (a, b, c, d) on both runtimes
    with connect("ws://127.0.0.1:%d/ws" % sim.port, open_timeout=10) as ws:
        ws.recv(timeout=5)
        ws.send(json.dumps({"cmd": "motors", "d": 0, "a": 0, "id": 2}))
        for _ in range(3):  # the reply, and maybe a state push
            m = dict(json.loads(ws.recv(timeout=5), object_pairs_hook=list))
            if m["type"] == "reply":
                break
        assert [k for k, _ in m["result"]] == ["a", "b", "c", "d"]


def test_websocket_oversize_message_closes_only_that_socket(sim):
    with connect("ws://127.0.0.1:%d/ws" % sim.port, open_timeout=10) as ws:
        ws.recv(timeout=5)
        ws.send("x" * 5000)
        with pytest.raises(ConnectionClosed) as e:
            for _ in range(5):
                ws.recv(timeout=5)
        assert e.value.rcvd.code == 1009
    assert sim.json("/health") == {"healthy": True}


def _keys(sim, path):
    # The body's keys in the order the firmware wrote them.
    st, headers, body = sim.get(path, headers={"Accept": "*/*"})
    assert st == 200, (path, st, body)
    return [k for k, v in json.loads(body, object_pairs_hook=list)]


def test_bodies_keep_the_api_reference_order(sim):
    # MicroPython's dicts are not insertion-ordered: where the API reference
    # (and the README for /heartbeat and the /st answers) shows an order, both
    # runtimes write it.
    assert _keys(sim, "/config") == ["motor_mode", "motor_count", "motors"]
    assert _keys(sim, "/motors?d=0&a=0") == ["a", "b", "c", "d"]
    assert _keys(sim, "/motor/c/0") == ["motor", "power"]
    assert _keys(sim, "/battery") == ["voltage", "voltage_mv", "percentage"]
    assert _keys(sim, "/") == ["status", "message", "endpoints"]
    assert _keys(sim, "/st/1") == ["id", "position", "speed", "load", "voltage", "temperature", "moving",
                                   "current", "error"]
    # the README's other ST3215 and heartbeat answers, as its tables show them
    assert _keys(sim, "/heartbeat") == ["ok", "timeout_ms"]
    assert _keys(sim, "/st/1/pos/2048?speed=500") == ["id", "position", "speed", "acc"]
    assert _keys(sim, "/st/all?1=2048&2=2048") == ["moved", "positions", "speed", "acc"]
    assert _keys(sim, "/st/2/torque/1") == ["id", "torque"]
    assert _keys(sim, "/st/torque/1") == ["ids", "torque"]
    assert _keys(sim, "/st/3/ping") == ["id", "ok", "error"]
    assert _keys(sim, "/st/telemetry") == ["ms", "ids", "hz", "max_hz"]


def test_forgotten_parts_answer_again_the_same(sim):
    # The cold parts (setup, refusals, the update's status, the WebSocket's)
    # are forgotten after each request or their last client: the next
    # request loads them again and gets the same answer, head and body.
    for path, status in (("/settings", 200), ("/config", 200), ("/", 200), ("/nope", 404),
                         ("/servo/999", 400), ("/ota", 200), ("/ota/rollback", 409), ("/ws", 400)):
        first = sim.get(path, headers={"Accept": "*/*"})
        again = sim.get(path, headers={"Accept": "*/*"})
        assert first[0] == status, (path, first)
        assert again == first, path
    page = sim.get("/ui")
    assert page[0] == 200 and page[2].startswith(b"<!doctype html>")
    assert sim.get("/ui") == page
    refused = sim.raw(b"GET / HTTP/2.0\r\n\r\n")
    assert b" 400 " in refused.split(b"\r\n", 1)[0] and b"HTTP version must be" in refused
    assert sim.raw(b"GET / HTTP/2.0\r\n\r\n") == refused
    for i in range(2):
        with connect("ws://127.0.0.1:%d/ws" % sim.port, open_timeout=10) as ws:
            assert json.loads(ws.recv(timeout=5))["type"] == "state"
            ws.send(json.dumps({"cmd": "servo", "angle": 40 + i, "id": i}))
            while True:
                m = json.loads(ws.recv(timeout=5))
                if m["type"] == "reply":
                    break
            assert m == {"type": "reply", "cmd": "servo", "id": i, "result": {"angle": 40 + i}}
