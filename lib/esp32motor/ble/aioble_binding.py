# The board's BLE binding: serves the ble face's table through aioble. Thin
# on purpose: every decision lives in the face, which the host tests cover.
# The hardware layer hands in bluetooth.UUID (hw.device.Board.ble).
import asyncio

import aioble

from . import CHARACTERISTICS, NAME, SERVICE_UUID, adv_payload, scan_response
from ..compat import const

_ADV_INTERVAL_US = const(100000)
_MTU = const(131)  # one ATT write can carry the longest receive buffer (128)


class Binding:
    def __init__(self, uuid_type):
        self.UUID = uuid_type

    def _make(self, service, row):
        key, lbl, uuid, props, length, buf = row
        kw = {"read": "R" in props, "notify": "N" in props}
        if "W" in props:
            # capture: each write arrives with its own bytes, in order
            return aioble.BufferedCharacteristic(service, self.UUID(uuid), write=True, capture=True, max_len=buf, **kw)
        return aioble.Characteristic(service, self.UUID(uuid), **kw)

    async def run(self, gatt):
        aioble.config(gap_name=NAME, mtu=_MTU)
        service = aioble.Service(self.UUID(SERVICE_UUID))
        chars = {}
        for row in CHARACTERISTICS:
            chars[row[0]] = self._make(service, row)
        aioble.register_services(service)
        for row in CHARACTERISTICS:
            if "R" in row[3]:
                chars[row[0]].write(gatt.read(row[0]))

        def update(key, frame, notify):
            chars[key].write(frame, send_update=notify)

        gatt.update = update
        tasks = [asyncio.create_task(_writes(gatt, r[0], chars[r[0]])) for r in CHARACTERISTICS if "W" in r[3]]
        adv, resp = adv_payload(), scan_response()
        gatt.serving()
        try:
            while True:  # advertising restarts after every disconnect
                conn = await aioble.advertise(_ADV_INTERVAL_US, adv_data=adv, resp_data=resp, connectable=True)
                if conn is None:  # aioble returns None when the task is cancelled
                    return
                who = conn.device.addr_hex()
                gatt.connected(who)
                await conn.disconnected(timeout_ms=None)
                gatt.disconnected(who)
        finally:
            for t in tasks:
                t.cancel()
            aioble.stop()  # radio off: after Ctrl-C nothing answers that cannot act


async def _writes(gatt, key, ch):
    while True:
        conn, data = await ch.written()
        # aioble keeps the value handle private; it is only logged
        await gatt.write(key, data, ch._value_handle or 0)
