# The server's own socket handling in-process on 127.0.0.1: a client that
# never finishes its request head loses the connection (the timeout is
# shortened here), and serve() prints its one line and releases the port.
import asyncio
import contextlib
import json

from esp32motor import http
from esp32motor.http import server
from helpers import make_app
from support.api_server import listening, stop
from support.half_sent import body_never_sent, stalled_head, whole
from support.http_sim import free_port
from support.ws_client import open_ws, reply, text, until


async def _listening():
    return await listening()


def test_stalled_head_is_dropped(monkeypatch):
    monkeypatch.setattr(server, "_HEAD_TIMEOUT_S", 0.3)

    async def main():
        app, api, port, task = await _listening()
        r, w = await stalled_head(port, b"GET /motor/a/50 HTTP/1.1\r\nHost: x\r\n")  # and nothing more
        data = await asyncio.wait_for(r.read(), 5)
        w.close()
        api.shutdown()
        await asyncio.wait_for(task, 5)
        return app, data

    app, data = asyncio.run(main())
    assert b"200" not in data
    assert app.state.motors == [0, 0, 0, 0]


def test_head_timeout_spares_connections_past_their_head(monkeypatch):
    # One sweep closes the stalled connection; a WebSocket opened before it
    # (its head long done) still answers after several sweeps.
    monkeypatch.setattr(server, "_HEAD_TIMEOUT_S", 0.3)

    async def main():
        app, api, port, task = await _listening()
        wr, ww, upgrade, _ = await open_ws(port)
        sr, sw = await stalled_head(port, b"GET /motor/a/50 HTTP/1.1\r\n")  # and nothing more
        stalled = await asyncio.wait_for(sr.read(), 5)
        await asyncio.sleep(0.7)
        ww.write(text({"cmd": "motors", "a": 20, "id": 1}))
        await ww.drain()
        op, p = await until(wr, reply)
        replies = [json.loads(p)]
        moving = list(app.state.motors)  # the socket's close stops them
        ww.close()
        sw.close()
        api.shutdown()
        await asyncio.wait_for(task, 5)
        return moving, upgrade, stalled, replies

    moving, upgrade, stalled, replies = asyncio.run(main())
    assert b" 101 " in upgrade
    assert stalled == b""
    assert [r["result"] for r in replies if r.get("type") == "reply"] == [{"a": 20, "b": None, "c": None, "d": None}]
    assert moving == [20, 0, 0, 0]


def test_serve_prints_one_line_and_frees_the_port():
    async def main():
        app = make_app(manual=False)
        lines = []
        app.log = lines.append
        app.board.http_port = port = free_port()
        task = asyncio.create_task(http.serve(app))
        for _ in range(300):
            if lines:
                break
            await asyncio.sleep(0.01)
        r, w = await asyncio.open_connection("127.0.0.1", port)
        w.write(b"GET /health HTTP/1.1\r\n\r\n")
        answer = await asyncio.wait_for(r.read(), 5)
        w.close()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        # a simulated reboot starts a new server on the same port
        again = await asyncio.start_server(lambda r, w: None, "127.0.0.1", port)
        again.close()
        return lines, port, answer

    lines, port, answer = asyncio.run(main())
    assert lines == ["HTTP on http://127.0.0.1:%d/" % port]
    assert answer.startswith(b"HTTP/1.0 200") and answer.endswith(b'{"healthy": true}')


def test_port_in_use_is_logged():
    async def main():
        app = make_app(manual=False)
        lines = []
        app.log = lines.append
        blocker = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
        app.board.http_port = blocker.sockets[0].getsockname()[1]
        try:
            await http.serve(app)
        except OSError:
            pass
        finally:
            blocker.close()
        return lines

    lines = asyncio.run(main())
    assert len(lines) == 1 and lines[0].startswith("http: cannot listen on 127.0.0.1:"), lines


def test_a_close_that_fails_does_not_end_the_sweeps(monkeypatch):
    # A socket the client already reset may raise on close: the others in
    # their head are closed all the same, and later ones still are.
    monkeypatch.setattr(server, "_HEAD_TIMEOUT_S", 0.2)

    class Stalled:  # a client that never sends its head
        async def read(self, n):
            await asyncio.Event().wait()

    class Writer:
        def __init__(self, fails=False):
            self.fails = fails
            self.closed = False

        def get_extra_info(self, name):
            return ("127.0.0.1", 1234)

        def close(self):
            self.closed = True
            if self.fails:
                raise OSError(104)

        async def wait_closed(self):
            pass

    async def until_closed(writers):
        for _ in range(200):
            if all(w.closed for w in writers):
                return
            await asyncio.sleep(0.01)

    async def main():
        api = http.create_app(make_app(manual=False))
        first = [Writer(fails=True), Writer()]
        tasks = [asyncio.create_task(api.handle_request(Stalled(), w)) for w in first]
        await until_closed(first)
        late = Writer()
        tasks.append(asyncio.create_task(api.handle_request(Stalled(), late)))
        await until_closed([late])
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        return [w.closed for w in first + [late]], api.conns

    closed, heads = asyncio.run(main())
    assert closed == [True, True, True]
    assert heads == {}


def _clean(capfd, caplog):
    out, err = capfd.readouterr()
    text = out + err + caplog.text
    assert "Traceback" not in text and "Exception in callback" not in text, text


def test_issue20_body_that_never_arrives_is_closed_and_never_run(monkeypatch, capfd, caplog):
    # A complete head with Content-Length: 5 and no body was held open
    # forever, and ran when the body came 90 s later.
    monkeypatch.setattr(server, "_HEAD_TIMEOUT_S", 0.3)

    async def main():
        app, api, port, task = await listening()
        answers = await body_never_sent(port)
        left = len(api.conns)
        await stop(api, task)
        return app, answers, left

    app, answers, left = asyncio.run(main())
    assert answers == [b"", b"", b""]
    assert left == 0
    assert app.state.motors == [0, 0, 0, 0]
    _clean(capfd, caplog)


def test_issue20_truncated_body_half_close_and_reset_log_nothing(capfd, caplog):
    # Content-Length larger than the body, then a half-close: one
    # IncompleteReadError traceback per client before.
    import socket
    import struct

    async def main():
        app, api, port, task = await listening()
        for i in range(20):
            r, w = await asyncio.open_connection("127.0.0.1", port)
            w.write(b"GET /motors?a=1 HTTP/1.1\r\nContent-Length: 50\r\n\r\nabc")
            await w.drain()
            if i % 2:
                w.write_eof()  # half-close
                await asyncio.wait_for(r.read(), 5)
            else:  # reset
                w.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            w.close()
        for _ in range(500):  # until the server has let them go (a loaded host is slow to), at most 5 s
            if not api.conns:
                break
            await asyncio.sleep(0.01)
        left = len(api.conns)
        await stop(api, task)
        return app, left

    app, left = asyncio.run(main())
    assert left == 0
    assert app.state.motors == [0, 0, 0, 0]
    assert app.logs == []  # not even a short line
    _clean(capfd, caplog)


def test_socket_cap_drops_the_longest_idle_first(monkeypatch):
    monkeypatch.setattr(server, "_MAX_SOCKETS", 3)

    async def main():
        app, api, port, task = await listening()
        idle = []
        for _ in range(3):  # three stalled heads fill the cap
            idle.append(await stalled_head(port))
            await asyncio.sleep(0.05)
        answer = await whole(port)
        first = await asyncio.wait_for(idle[0][0].read(), 5)  # the oldest was dropped
        still = len(api.conns)
        for _, iw in idle:
            iw.close()
        await stop(api, task)
        return answer, first, still

    answer, first, still = asyncio.run(main())
    assert answer.startswith(b"HTTP/1.0 200") or answer.startswith(b"HTTP/1.1 200"), answer
    assert first == b""
    assert still == 2
