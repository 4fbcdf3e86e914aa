#!/usr/bin/env python3
# The HTTP baseline: a bare microdot app with one trivial route (the same
# path and query as the benchmark's) and a WebSocket echo, started the way
# tools/sim.py starts the firmware and announcing itself with the same line.
import argparse
import asyncio
import signal
import sys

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
    print("HTTP on http://127.0.0.1:%d/" % port, flush=True)
    await task


def _terminate(signum, frame):
    raise SystemExit(0)


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--http-port", type=int, default=8081)
    args = p.parse_args()
    signal.signal(signal.SIGTERM, _terminate)
    try:
        asyncio.run(main(args.http_port))
    except (KeyboardInterrupt, SystemExit):
        pass
    sys.exit(0)
