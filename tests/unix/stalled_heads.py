# Runs under the MicroPython unix port (tests/test_http_timeouts.py): the
# app's HTTP server in this process, three clients that stall in their head;
# after the head timeout every one is closed and nothing of them is left:
# no task polling a socket (asyncio's I/O queue holds just the listener), no
# connection record. Prints one line of JSON.
import asyncio
import json
import sys

from esp32motor import http
from esp32motor.app import App
from simulator.board import SimBoard


async def client(port, data, out):
    r, w = await asyncio.open_connection("127.0.0.1", port)
    t0 = asyncio.ticks()
    if data:
        w.write(data)
        await w.drain()
    got = await r.read(100)
    out.append((asyncio.ticks_diff(asyncio.ticks(), t0), got))
    w.close()
    await w.wait_closed()


async def main(port, storage):
    board = SimBoard(storage, http_port=port)
    app = App(board, log=lambda *a: None)
    api = http.create_app(app)
    server = asyncio.create_task(api.start_server(host="127.0.0.1", port=port))
    while api.server is None:
        await asyncio.sleep_ms(10)
    io = asyncio.core._io_queue.map
    listening = len(io)
    out = []
    clients = [asyncio.create_task(client(port, d, out))
               for d in (b"", b"GET /motor/a/50 HTTP/1.1\r\n", b"GET /motor/a/50 HTTP/1.1\r\nHost: x\r\n")]
    await asyncio.sleep_ms(500)
    during = len(io)
    for c in clients:
        await c
    await asyncio.sleep_ms(200)
    print(json.dumps({"listening": listening, "during": during, "after": len(io), "conns": len(api.conns),
                      "closed_ms": [t for t, _ in out], "answers": [len(b) for _, b in out],
                      "motors": list(app.state.motors)}))
    api.server.close()
    server.cancel()


asyncio.run(main(int(sys.argv[1]), sys.argv[2]))
