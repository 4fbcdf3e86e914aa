# Raw loopback clients for the connection-limit tests, in-process and against
# the simulator alike: requests sent in part (a head that never ends, a body
# that never comes), a request sent whole, and whether the server closed.
import asyncio


async def stalled_head(port, head=b"GET /health HTTP/1.1\r\n"):
    # A client that sends the start of a request head, then nothing: -> (reader, writer)
    r, w = await asyncio.open_connection("127.0.0.1", port)
    w.write(head)
    await w.drain()
    return r, w


async def whole(port, request=b"GET /health HTTP/1.1\r\n\r\n", timeout=5):
    # One request sent whole: -> everything the server answered before closing
    r, w = await asyncio.open_connection("127.0.0.1", port)
    w.write(request)
    await w.drain()
    try:
        return await asyncio.wait_for(r.read(), timeout)
    finally:
        w.close()


async def body_never_sent(port, clients=3, timeout=5):
    # Complete heads that announce a 5-byte body which never comes; the body
    # follows once the server has closed, so nothing may run: -> what each
    # client read
    socks = []
    for _ in range(clients):
        socks.append(await stalled_head(port, b"GET /motors?a=1 HTTP/1.1\r\nContent-Length: 5\r\n\r\n"))
    answers = [await asyncio.wait_for(r.read(), timeout) for r, w in socks]
    for r, w in socks:  # the body, late
        try:
            w.write(b"12345")
            await w.drain()
        except OSError:
            pass
    await asyncio.sleep(0.3)
    for r, w in socks:
        w.close()
    return answers


async def closed(r, timeout):
    # True when the server closed this socket within timeout s
    try:
        return await asyncio.wait_for(r.read(), timeout) == b""
    except asyncio.TimeoutError:
        return False
    except OSError:
        return True
