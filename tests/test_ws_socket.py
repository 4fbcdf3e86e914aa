# /ws over real loopback sockets, in-process: RFC 6455 framing however the
# bytes are split, protocol errors fail the connection with their close code
# and stop the motors that socket held, the cap, the idle timeout, token
# changes. The reproductions of issue 20 are named cases; the log stays clean.
import asyncio
import json

from support.api_server import listening, stop
from esp32motor.http import ws
from support.half_sent import whole
from support.ws_client import answer_pings, close_code, closing, frame, frames_until_close, open_ws, reply, text, until


def clean(capfd, caplog):
    out, err = capfd.readouterr()
    text = out + err + caplog.text
    assert "Traceback" not in text, text


def run(coro):
    return asyncio.run(coro)


def test_issue20_header_split_across_segments(capfd, caplog):
    # a frame's 2-byte header in two TCP segments closed the connection
    async def main():
        app, api, port, task = await listening()
        r, w, status, _ = await open_ws(port)
        assert b" 101 " in status
        data = text({"cmd": "motors", "a": 25, "id": 1})
        for i in range(len(data)):  # one byte per segment
            w.write(data[i:i + 1])
            await w.drain()
            await asyncio.sleep(0.002)
        op, p = await until(r, reply)
        got = json.loads(p)
        moving = list(app.state.motors)
        w.close()
        await stop(api, task)
        return got, moving

    got, moving = run(main())
    assert got["result"]["a"] == 25 and moving[0] == 25
    clean(capfd, caplog)


def test_issue20_burst_of_10000_commands_all_answered(capfd, caplog):
    async def main():
        app, api, port, task = await listening()
        r, w, status, _ = await open_ws(port)
        n = 10000
        burst = b"".join(text({"cmd": "motors", "a": i % 100, "id": i}) for i in range(n))

        async def writer():
            w.write(burst)
            await w.drain()

        wt = asyncio.create_task(writer())
        ids = []
        while len(ids) < n:
            op, p = await until(r, reply, 20)
            ids.append(json.loads(p)["id"])
        await wt
        w.close()
        await stop(api, task)
        return ids

    ids = run(main())
    assert ids == list(range(10000))
    clean(capfd, caplog)


def _fails(data, drive=True):
    # A driving socket sends `data`: -> (close code, reason, motors after, log)
    async def main():
        app, api, port, task = await listening()
        r, w, status, _ = await open_ws(port)
        if drive:
            w.write(text({"cmd": "motors", "a": 40}))
            await until(r, reply)
        w.write(data)
        await w.drain()
        op, p = await until(r, closing)
        for _ in range(100):
            if not any(app.state.motors):
                break
            await asyncio.sleep(0.01)
        motors = list(app.state.motors)
        w.close()
        await stop(api, task)
        return close_code(p) + (motors, app.logs)

    return run(main())


def test_issue20_protocol_errors_fail_with_rfc_codes_and_stop_the_holder(capfd, caplog):
    cases = (
        ("unmasked", frame(1, b'{"cmd": "motors", "a": 99}', masked=False), 1002),
        ("rsv1", frame(1, b'{"cmd": "state"}', rsv=0x40), 1002),
        ("opcode 3", frame(3, b"x"), 1002),
        ("opcode 0xB", frame(0xB, b"x"), 1002),
        ("binary", frame(2, b'{"cmd": "motors", "a": 99}'), 1003),
        ("ping of 512 bytes", frame(9, b"p" * 512), 1002),
        ("fragmented ping", frame(9, b"p", fin=False), 1002),
        ("continuation first", frame(0, b"x"), 1002),
        ("too big", frame(1, b" " * 600), 1009),
    )
    for name, data, code in cases:
        got, reason, motors, logs = _fails(data)
        assert got == code, (name, got, reason)
        assert reason, name
        assert motors == [0, 0, 0, 0], name  # never ran as a motor command, and the holder's stop
        assert "motors stopped: websocket disconnect" in logs, name
    clean(capfd, caplog)


def test_client_close_is_echoed():
    got, reason, motors, logs = _fails(frame(8, (1000).to_bytes(2, "big") + b"bye"), drive=False)
    assert got == 1000


def test_ping_is_answered_and_fragments_are_joined():
    async def main():
        app, api, port, task = await listening()
        r, w, status, _ = await open_ws(port)
        w.write(frame(9, b"hello"))
        op, p = await until(r, lambda op, p: op == 10)
        w.write(frame(1, b'{"cmd": "motors",', fin=False) + frame(9, b"") + frame(0, b' "b": 7}'))
        op2, p2 = await until(r, reply)
        w.close()
        await stop(api, task)
        return p, json.loads(p2), app.state.motors

    pong, got, motors = run(main())
    assert pong == b"hello"
    assert got["result"]["b"] == 7


def test_mid_frame_disconnect_stops_the_holder_and_logs_no_traceback(capfd, caplog):
    async def main():
        app, api, port, task = await listening()
        r, w, status, _ = await open_ws(port)
        w.write(text({"cmd": "motors", "a": 40}))
        await until(r, reply)
        w.write(text({"cmd": "state"})[:5])  # half a frame, then gone
        await w.drain()
        w.close()
        for _ in range(200):
            if not any(app.state.motors):
                break
            await asyncio.sleep(0.01)
        await stop(api, task)
        return app.state.motors, app.logs

    motors, logs = run(main())
    assert motors == [0, 0, 0, 0]
    assert [ln for ln in logs if "websocket" in ln] == ["motors stopped: websocket disconnect"]
    clean(capfd, caplog)


def test_cap_refuses_the_fifth_websocket(capfd, caplog):
    async def main():
        app, api, port, task = await listening()
        socks = [await open_ws(port) for _ in range(ws.MAX_CLIENTS)]
        r, w, status, head = await open_ws(port)
        body = await asyncio.wait_for(r.read(), 5)
        for s in socks:
            s[1].close()
        w.close()
        await stop(api, task)
        return [s[2] for s in socks], status, body

    ok, status, body = run(main())
    assert all(b" 101 " in s for s in ok)
    assert b" 503 " in status
    assert json.loads(body) == {"error": "Too many WebSocket clients (at most 4 at once): close one first"}
    clean(capfd, caplog)


def test_idle_websocket_is_pinged_then_closed(monkeypatch):
    # the module the next client's session runs (the last client's end
    # forgets it, so the one imported above may be gone)
    from esp32motor.http import ws as live

    monkeypatch.setattr(live, "_WATCH_MS", 100)

    async def main():
        app, api, port, task = await listening()
        app.board.ws_idle_ms = 600  # as the simulator's --ws-idle-ms
        quiet = await open_ws(port)
        answering = await open_ws(port)
        pings = await answer_pings(answering, 1.5)  # the answering one pongs every ping; the quiet one never does
        frames, p = await frames_until_close(quiet[0])
        alive = len(api.hub.clients)
        quiet[1].close()
        answering[1].close()
        await stop(api, task)
        return frames, close_code(p), pings, alive

    frames, (code, reason), pings, alive = run(main())
    assert 9 in frames  # pinged at half the time
    assert (code, reason) == (1001, "Idle for 0 s")
    assert pings >= 2
    assert alive == 1  # the one that answers stays


def test_issue20_token_change_closes_open_websockets(capfd, caplog):
    # a socket opened before the token (or under token A, after a change to
    # B) kept driving
    async def main():
        app, api, port, task = await listening()
        before = await open_ws(port)
        app.commands.set_setting("api_token", "A")
        op, p = await until(before[0], closing)
        first = close_code(p)
        under_a = await open_ws(port, b"?token=A")
        under_a[1].write(text({"cmd": "motors", "a": 30}))
        await until(under_a[0], reply)
        app.commands.set_setting("api_token", "B")
        op, p = await until(under_a[0], closing)
        second = close_code(p)
        for _ in range(100):
            if not any(app.state.motors):
                break
            await asyncio.sleep(0.01)
        motors = list(app.state.motors)
        refused = await open_ws(port, b"?token=A")
        again = await open_ws(port, b"?token=B")
        app.commands.set_setting("api_token", "B")  # the same value: nothing closes
        await asyncio.sleep(0.1)
        again[1].write(text({"cmd": "state"}))
        op, p = await until(again[0], reply)
        for s in (before, under_a, refused, again):
            s[1].close()
        await stop(api, task)
        return first, second, motors, refused[2], json.loads(p)["type"]

    first, second, motors, refused, last = run(main())
    assert first == (1008, "API token changed") and second == (1008, "API token changed")
    assert motors == [0, 0, 0, 0]
    assert b" 401 " in refused
    assert last == "reply"
    clean(capfd, caplog)


def test_socket_cap_closes_the_longest_idle_websocket(monkeypatch):
    from esp32motor.http import server

    monkeypatch.setattr(server, "_MAX_SOCKETS", 2)

    async def main():
        app, api, port, task = await listening()
        quiet = await open_ws(port)
        busy = await open_ws(port)
        await asyncio.sleep(0.05)
        busy[1].write(text({"cmd": "state"}))
        await until(busy[0], reply)
        answer = await whole(port)  # a third socket
        op, p = await until(quiet[0], closing)
        busy[1].write(text({"cmd": "state"}))
        op2, p2 = await until(busy[0], reply)
        for s in (quiet, busy):
            s[1].close()
        await stop(api, task)
        return answer, close_code(p), op2

    answer, (code, reason), op2 = run(main())
    assert b" 200 " in answer.split(b"\r\n", 1)[0]
    assert code == 1001 and reason.startswith("Too many connections")
    assert op2 == 1  # the active one stays
