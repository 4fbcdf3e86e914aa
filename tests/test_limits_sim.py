# Issue 20's bounded connections against the simulator as a process, once
# per runtime (CPython and the MicroPython unix port), over real sockets:
# a body that never arrives, the socket cap (8) dropping the longest idle
# connection, the WebSocket cap (4), the idle WebSocket ping and close
# (shortened with the simulator's --ws-idle-ms). The in-process versions
# with shortened limits are in test_http_limits.py and test_ws_socket.py.
import asyncio
import json

import pytest

from support.half_sent import body_never_sent, closed, stalled_head, whole
from support.sim_proc import Sim
from support.ws_client import answer_pings, close_code, closing, frames_until_close, open_ws, reply, text, until

_SOCKETS = 8     # http/server.py's _MAX_SOCKETS
_WEBSOCKETS = 4  # http/ws.py's MAX_CLIENTS


@pytest.fixture
def sim(tmp_path, runtime):
    s = Sim(tmp_path, "--ws-idle-ms", "3000", runtime=runtime)
    yield s
    log = s.stop()
    assert "Traceback" not in log, log


def test_issue20_body_that_never_arrives_is_closed_and_never_run(sim):
    before = sim.get("/motors")

    assert asyncio.run(body_never_sent(sim.port, timeout=15)) == [b"", b"", b""]
    assert sim.get("/motors") == before == (200, {"a": None, "b": None, "c": None, "d": None})


def test_socket_cap_drops_the_longest_idle_first(sim):
    async def main():
        idle = []
        for _ in range(_SOCKETS):  # stalled heads fill the cap
            idle.append(await stalled_head(sim.port))
            await asyncio.sleep(0.05)
        answer = await whole(sim.port)
        first = await closed(idle[0][0], 5)  # the oldest was dropped
        others = [await closed(ir, 0.1) for ir, _ in idle[1:]]
        for _, iw in idle:
            iw.close()
        return answer, first, others

    answer, first, others = asyncio.run(main())
    assert answer.split(b"\r\n", 1)[0].endswith(b" 200 OK"), answer
    assert first
    assert others == [False] * (_SOCKETS - 1)


def test_cap_refuses_the_fifth_websocket(sim):
    async def main():
        socks = [await open_ws(sim.port) for _ in range(_WEBSOCKETS)]
        r, w, status, head = await open_ws(sim.port)
        body = await asyncio.wait_for(r.read(), 5)
        for s in socks:
            s[1].close()
        w.close()
        return [s[2] for s in socks], status, body

    ok, status, body = asyncio.run(main())
    assert all(b" 101 " in s for s in ok)
    assert b" 503 " in status
    assert json.loads(body) == {"error": "Too many WebSocket clients (at most 4 at once): close one first"}


def test_idle_websocket_is_pinged_then_closed(sim):
    async def main():
        quiet = await open_ws(sim.port)
        answering = await open_ws(sim.port)
        pings = await answer_pings(answering, 6)  # the answering one pongs every ping; the quiet one never does
        frames, p = await frames_until_close(quiet[0])
        answering[1].write(text({"cmd": "state", "id": 7}))
        op2, p2 = await until(answering[0], reply)
        quiet[1].close()
        answering[1].close()
        return frames, close_code(p), pings, json.loads(p2)

    frames, (code, reason), pings, still = asyncio.run(main())
    assert 9 in frames  # pinged at half the time
    assert (code, reason) == (1001, "Idle for 3 s")
    assert pings >= 2
    assert still.get("id") == 7 and still["type"] == "reply", still  # the one that answers stays


def test_socket_cap_closes_the_longest_idle_websocket(sim):
    async def main():
        quiet = await open_ws(sim.port)
        busy = await open_ws(sim.port)
        heads = []
        for _ in range(_SOCKETS - 2):  # stalled heads, newer than the quiet socket
            await asyncio.sleep(0.05)
            heads.append(await stalled_head(sim.port))
        busy[1].write(text({"cmd": "state"}))
        await until(busy[0], reply)
        answer = await whole(sim.port)  # one socket past the cap
        op, p = await until(quiet[0], closing)
        busy[1].write(text({"cmd": "state"}))
        op2, p2 = await until(busy[0], reply)
        heads_open = [not await closed(hr, 0.1) for hr, _ in heads]
        for s in (quiet, busy):
            s[1].close()
        for _, hw in heads:
            hw.close()
        return answer, close_code(p), op2, heads_open

    answer, (code, reason), op2, heads_open = asyncio.run(main())
    assert b" 200 " in answer.split(b"\r\n", 1)[0]
    assert code == 1001 and reason.startswith("Too many connections")
    assert op2 == 1  # the active one stays
    assert all(heads_open)
