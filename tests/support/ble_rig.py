# The real app on the simulated board in BLE mode, with a central on its
# in-process virtual link (tools/ble_central.py's Central), for the tests.
import asyncio

from bumble.link import LocalLink

from ble_central import Central
from helpers import make_app


class Rig:
    def __init__(self, motor_mode="four_motor", settings=None, manual=False, **kw):
        self.app = make_app(motor_mode, manual=manual, **kw)
        self.link = self.app.board.ble_link = LocalLink()
        self.app.settings.update(settings or {"radio_mode": "ble"})
        self.central = Central(self.link)

    async def __aenter__(self):
        self.task = asyncio.create_task(self.app.run())
        await self.central.start()
        return self

    async def __aexit__(self, *exc):
        self.app.stop("test")
        await asyncio.wait_for(self.task, 5)
        self.app.shutdown("test")
        self.central.close()

    async def client(self, mtu=None):
        return await (await self.central.connect(mtu)).discover()

    def logs(self, prefix="ble: "):
        return [x for x in self.app.logs if x.startswith(prefix)]

    async def until(self, pred, timeout=5):
        for _ in range(int(timeout / 0.01)):
            if pred():
                return True
            await asyncio.sleep(0.01)
        return False


def goal(servo):
    return servo.t[42] | servo.t[43] << 8  # goal position register of a virtual servo


def run(coro):
    asyncio.run(asyncio.wait_for(coro, 60))
