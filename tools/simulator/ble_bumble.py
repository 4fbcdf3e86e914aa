# Host BLE binding: serves the firmware's own GATT table and handlers
# (esp32motor.ble) through Bumble, a complete BLE host stack. Without
# a transport it runs on a private in-process virtual controller; with one
# (tools/sim.py --ble tcp-client:HOST:PORT, usb:0, ...) any BLE central
# reaches it over that controller.
import asyncio

from bumble.att import ATT_READ_NOT_PERMITTED_ERROR, ATT_WRITE_NOT_PERMITTED_ERROR, ATT_Error
from bumble.controller import Controller
from bumble.device import AdvertisingType, Device
from bumble.gatt import Characteristic, CharacteristicValue, Service
from bumble.hci import Address
from bumble.host import Host
from bumble.link import LocalLink
from bumble.transport import open_transport
from bumble.transport.common import AsyncPipeSink

from esp32motor import ble

ADDRESS = "F0:E3:91:00:40:01"  # random static address of the simulated board
_PROPS = {"R": Characteristic.Properties.READ, "W": Characteristic.Properties.WRITE,
          "N": Characteristic.Properties.NOTIFY}
_PERMS = {"R": Characteristic.READABLE, "W": Characteristic.WRITEABLE}


def build_service(gatt):
    # The seed's table as Bumble attributes; values come from `gatt`.
    chars = {}
    for key, label, uuid, props, length, buf in ble.CHARACTERISTICS:
        p = Characteristic.Properties(0)
        perms = Characteristic.Permissions(0)
        for flag in props:
            p |= _PROPS[flag]
            perms |= _PERMS.get(flag, 0)
        ch = Characteristic(uuid, p, perms, None)
        ch.value = CharacteristicValue(
            read=_reader(gatt, key) if "R" in props else _refuse(ATT_READ_NOT_PERMITTED_ERROR),
            write=_writer(gatt, key, ch) if "W" in props else _refuse(ATT_WRITE_NOT_PERMITTED_ERROR),
        )
        chars[key] = ch
    return Service(ble.SERVICE_UUID, list(chars.values())), chars


def _refuse(code):
    # Bumble's server leaves permission checks to the value: answer with the
    # ATT error a phone's stack gives for a write-only or read-only attribute.
    def refuse(connection, value=None):
        raise ATT_Error(code)

    return refuse


def _settle(fut):
    # An event's handler that fills `fut` unless it is done: a stop cancels
    # the future awaited, and closing the transport then still reports the
    # connection's end (Bumble's flush), which must not raise.
    def on(value=None, *rest):
        if not fut.done():
            fut.set_result(value)

    return on


def _reader(gatt, key):
    return lambda connection: gatt.read(key)


def _writer(gatt, key, ch):
    async def write(connection, value):
        await gatt.write(key, value, ch.handle)  # the ATT response waits for this

    return write


class Binding:
    # board.ble(binding) returns one; esp32motor.ble.serve awaits run(gatt).
    def __init__(self, transport=None, link=None):
        self.transport_name = transport
        self.link = link          # in-process: the LocalLink a test central joins
        self.device = None
        self.chars = {}
        self.connection = None
        self._transport = None
        self._controller = None
        self._pending = set()

    async def _open_device(self):
        if self.transport_name:
            self._transport = await open_transport(self.transport_name)
            return Device.with_hci(ble.NAME, Address(ADDRESS), self._transport.source, self._transport.sink)
        if self.link is None:
            self.link = LocalLink()
        ctl = self._controller = Controller("esp32-motor", link=self.link)
        return Device(name=ble.NAME, address=Address(ADDRESS), host=Host(ctl, AsyncPipeSink(ctl)))

    async def run(self, gatt):
        try:
            device = self.device = await self._open_device()
        except (OSError, ValueError) as e:  # e.g. the controllers are not running yet
            gatt.log("ble: cannot open Bumble transport %s (%s); BLE is off for this run" % (self.transport_name, e))
            return
        service, self.chars = build_service(gatt)
        device.add_service(service)
        gatt.update = self._update
        try:
            await device.power_on()
            gatt.serving()
            while True:  # advertising restarts after every disconnect
                connected = asyncio.get_running_loop().create_future()
                device.once(device.EVENT_CONNECTION, _settle(connected))
                await device.start_advertising(
                    advertising_type=AdvertisingType.UNDIRECTED_CONNECTABLE_SCANNABLE,
                    advertising_data=ble.adv_payload(),
                    scan_response_data=ble.scan_response(),
                    advertising_interval_min=20.0,
                    advertising_interval_max=20.0,
                )
                conn = self.connection = await connected
                gone = asyncio.get_running_loop().create_future()
                conn.once(conn.EVENT_DISCONNECTION, _settle(gone))
                gatt.connected(str(conn.peer_address))
                await gone
                self.connection = None
                gatt.disconnected(str(conn.peer_address))
        finally:
            gatt.update = None
            await self._close()

    def _update(self, key, frame, notify):
        # Reads are served live from the device state; only notify here.
        if notify and self.device is not None:
            t = asyncio.get_running_loop().create_task(self.device.notify_subscribers(self.chars[key], frame))
            self._pending.add(t)  # keep a reference until it is sent
            t.add_done_callback(self._pending.discard)

    async def _close(self):
        if self._controller is not None:
            self.link.remove_controller(self._controller)
            self._controller = None
        if self._transport is not None:
            await self._transport.close()
            self._transport = None
        self.device = None
