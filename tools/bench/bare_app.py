#!/usr/bin/env python3
# The HTTP baseline: a bare microdot app with one trivial route (the same
# path and query as the benchmark's) and a WebSocket echo, started the way
# tools/sim.py starts the firmware and announcing itself with the same line.
# Runs on CPython and under the MicroPython unix port (no signal module
# there: SIGTERM ends it at once, which is all a baseline needs).
import asyncio
import sys

try:
    import signal
except ImportError:
    signal = None

from microdot import Microdot
from microdot.websocket import with_websocket

app = Microdot()


@app.get("/motors")
async def motors(req):
    return {"a": 0}


@app.get("/ws")
@with_websocket
async def echo(req, ws):
    while True:
        await ws.send(await ws.receive())


async def main(port):
    task = asyncio.create_task(app.start_server(host="127.0.0.1", port=port))
    while app.server is None:
        await asyncio.sleep(0.01)
    print("HTTP on http://127.0.0.1:%d/" % port)
    sys.stdout.flush()
    await task


def _terminate(signum, frame):
    raise SystemExit(0)


if __name__ == "__main__":
    # bare_app.py [--http-port N]
    port = int(sys.argv[sys.argv.index("--http-port") + 1]) if "--http-port" in sys.argv else 8081
    if signal is not None:
        signal.signal(signal.SIGTERM, _terminate)
    try:
        asyncio.run(main(port))
    except (KeyboardInterrupt, SystemExit):
        pass
    sys.exit(0)
