# A BLE central on Bumble for the tests: scans, connects and talks GATT to
# the firmware's service over a virtual link (in-process or any transport),
# and Rig: the real app on the simulated board with a central on its link.
import asyncio

from bumble.controller import Controller
from bumble.core import UUID, AdvertisingData
from bumble.device import Device, Peer
from bumble.hci import Address
from bumble.host import Host
from bumble.link import LocalLink
from bumble.transport.common import AsyncPipeSink

from esp32motor import ble_gatt
from support import make_app

KEYS = dict((c[2], c[0]) for c in ble_gatt.CHARACTERISTICS)


class Central:
    def __init__(self, link=None, device=None):
        if device is None:
            ctl = Controller("central", link=link)
            device = Device(name="central", address=Address("C0:98:E5:49:00:01"), host=Host(ctl, AsyncPipeSink(ctl)))
            self._controller, self._link = ctl, link
        else:
            self._controller = None
        self.device = device
        self.connection = None

    async def start(self):
        await self.device.power_on()
        return self

    async def scan(self, name=ble_gatt.NAME, timeout=10):
        # The first advertisement (not a scan response) naming the board.
        found = asyncio.get_running_loop().create_future()

        def on_adv(adv):
            if adv.is_scan_response or found.done():
                return
            if adv.data.get(AdvertisingData.COMPLETE_LOCAL_NAME) == name:
                found.set_result(adv)

        self.device.on("advertisement", on_adv)
        await self.device.start_scanning(filter_duplicates=False)
        try:
            return await asyncio.wait_for(found, timeout)
        finally:
            self.device.remove_listener("advertisement", on_adv)
            await self.device.stop_scanning()

    async def connect(self, mtu=None):
        adv = await self.scan()
        conn = self.connection = await self.device.connect(adv.address)
        peer = Peer(conn)
        if mtu:
            await peer.request_mtu(mtu)
        return Client(peer, conn)

    def close(self):
        if self._controller is not None:
            self._link.remove_controller(self._controller)


class Client:
    def __init__(self, peer, conn):
        self.peer = peer
        self.connection = conn
        self.service = None
        self.chars = {}
        self.notified = {}

    async def discover(self):
        await self.peer.discover_services([UUID(ble_gatt.SERVICE_UUID)])
        services = self.peer.get_services_by_uuid(UUID(ble_gatt.SERVICE_UUID))
        assert len(services) == 1, services
        self.service = services[0]
        await self.service.discover_characteristics()
        for c in self.service.characteristics:
            self.chars[KEYS.get(str(c.uuid), str(c.uuid))] = c
        return self

    async def write(self, key, data):
        # Write Request (with response): raises if the GATT write fails.
        await self.chars[key].write_value(bytes(data), with_response=True)

    async def read(self, key):
        return bytes(await self.chars[key].read_value())

    async def subscribe(self, key):
        got = self.notified.setdefault(key, [])
        await self.chars[key].subscribe(lambda v: got.append(bytes(v)))
        return got

    async def disconnect(self):
        await self.connection.disconnect()


class Rig:
    # The real app on the simulated board in BLE mode, plus a central.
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
