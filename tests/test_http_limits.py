# The server's own socket handling in-process on 127.0.0.1: a client that
# never finishes its request head loses the connection (the timeout is
# shortened here), and serve() prints its one line and releases the port.
import asyncio
import contextlib

from esp32motor import http_api
from http_sim import free_port
from support import make_app


def test_stalled_head_is_dropped(monkeypatch):
    monkeypatch.setattr(http_api, "_HEAD_TIMEOUT_S", 0.3)

    async def main():
        app = make_app(manual=False)
        api = http_api.create_app(app)
        port = free_port()
        task = asyncio.create_task(api.start_server(host="127.0.0.1", port=port))
        while api.server is None:
            await asyncio.sleep(0.01)
        r, w = await asyncio.open_connection("127.0.0.1", port)
        w.write(b"GET /motor/a/50 HTTP/1.1\r\nHost: x\r\n")  # and nothing more
        await w.drain()
        data = await asyncio.wait_for(r.read(), 5)
        w.close()
        api.shutdown()
        await asyncio.wait_for(task, 5)
        return app, data

    app, data = asyncio.run(main())
    assert b"200" not in data
    assert app.state.motors == [0, 0, 0, 0]


def test_serve_prints_one_line_and_frees_the_port():
    async def main():
        app = make_app(manual=False)
        lines = []
        app.log = lines.append
        app.board.http_port = port = free_port()
        task = asyncio.create_task(http_api.serve(app))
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
            await http_api.serve(app)
        except OSError:
            pass
        finally:
            blocker.close()
        return lines

    lines = asyncio.run(main())
    assert len(lines) == 1 and lines[0].startswith("http: cannot listen on 127.0.0.1:"), lines
