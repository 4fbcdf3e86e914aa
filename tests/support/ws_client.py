# A raw WebSocket client over asyncio streams for the socket tests: frames
# exactly as the test builds them (split, unmasked, reserved), frames from
# the server as (opcode, payload).
import asyncio
import json
import os

from helpers import ws_frame

UPGRADE = (b"GET /ws%s HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")


def frame(op, payload, **kw):
    return ws_frame(op, payload, mask=os.urandom(4), **kw)


def text(obj):
    return frame(1, json.dumps(obj).encode())


async def open_ws(port, query=b""):
    # -> (reader, writer, status line of the answer, the whole answer head)
    r, w = await asyncio.open_connection("127.0.0.1", port)
    w.write(UPGRADE % query)
    await w.drain()
    head = await asyncio.wait_for(r.readuntil(b"\r\n\r\n"), 5)
    return r, w, head.split(b"\r\n", 1)[0], head


async def read_frame(r, timeout=5):
    b0, b1 = await asyncio.wait_for(r.readexactly(2), timeout)
    n = b1 & 0x7F
    if n == 126:
        n = int.from_bytes(await r.readexactly(2), "big")
    elif n == 127:
        n = int.from_bytes(await r.readexactly(8), "big")
    return b0 & 0x0F, await asyncio.wait_for(r.readexactly(n), timeout)


async def until(r, want, timeout=5):
    # frames until one that want(op, payload) accepts -> that frame
    while True:
        op, p = await read_frame(r, timeout)
        if want(op, p):
            return op, p


def reply(op, p):
    return op == 1 and json.loads(p).get("type") in ("reply", "error")


def closing(op, p):
    return op == 8


def close_code(p):
    return int.from_bytes(p[:2], "big"), p[2:].decode()


async def answer_pings(sock, seconds):
    # Reads sock's frames for `seconds`, answering each ping: -> how many came
    r, w = sock[0], sock[1]
    pings = 0
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    while loop.time() - t0 < seconds:
        op, p = await read_frame(r, 5)
        if op == 9:
            pings += 1
            w.write(frame(10, p))
    return pings


async def frames_until_close(r):
    # -> (the opcodes read, up to the close frame's; the close frame's payload)
    ops = []
    while True:
        op, p = await read_frame(r, 5)
        ops.append(op)
        if op == 8:
            return ops, p
