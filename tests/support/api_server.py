# The app's REST server in-process on a free loopback port (real sockets),
# for the socket tests: -> app, api, port, its task.
import asyncio

from esp32motor import http
from support.http_sim import free_port
from helpers import make_app


async def listening(**kw):
    app = make_app(manual=False, **kw)
    api = http.create_app(app)
    port = free_port()
    task = asyncio.create_task(api.start_server(host="127.0.0.1", port=port))
    while api.server is None:
        await asyncio.sleep(0.01)
    return app, api, port, task


async def stop(api, task):
    api.shutdown()
    await asyncio.wait_for(task, 5)
