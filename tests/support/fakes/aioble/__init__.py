# Stand-in for micropython-lib's aioble (tests only), written to its public
# API: Service, Characteristic(service, uuid, read=, write=, notify=,
# capture=, initial=), BufferedCharacteristic(max_len=), register_services,
# advertise(interval_us, adv_data=, resp_data=, connectable=) -> connection,
# connection.disconnected(), characteristic.write(data, send_update=),
# characteristic.written() -> (connection, data) with capture. It runs over
# the fake `bluetooth` module and its IRQ events, like the real one.
import asyncio
from collections import deque

import bluetooth

_READ, _WRITE_NR, _WRITE, _NOTIFY, _INDICATE = 0x02, 0x04, 0x08, 0x10, 0x20
_CAPTURE = 0x10000

ble = bluetooth.BLE()
_chars = {}       # value handle -> characteristic
_connections = {}
_pending = []     # connections waiting for advertise() to return them
_connect_event = None


class Device:
    def __init__(self, addr_type, addr):
        self.addr_type = addr_type
        self.addr = bytes(addr)

    def addr_hex(self):
        return ":".join("%02x" % b for b in self.addr)


class DeviceConnection:
    def __init__(self, device, conn_handle):
        self.device = device
        self._conn_handle = conn_handle
        self._gone = asyncio.Event()

    def is_connected(self):
        return self._conn_handle is not None

    async def disconnected(self, timeout_ms=None, disconnect=False):
        if disconnect and self.is_connected():
            ble.gap_disconnect(self._conn_handle)
        await self._gone.wait()

    async def disconnect(self, timeout_ms=2000):
        await self.disconnected(timeout_ms, disconnect=True)


def _irq(event, data):
    if event == 1:  # central connected
        conn_handle, addr_type, addr = data
        conn = DeviceConnection(Device(addr_type, addr), conn_handle)
        _connections[conn_handle] = conn
        _pending.append(conn)
        if _connect_event:
            _connect_event.set()
    elif event == 2:  # central disconnected
        conn = _connections.pop(data[0], None)
        if conn:
            conn._conn_handle = None
            conn._gone.set()
    elif event == 3:  # GATTS write
        conn_handle, handle = data
        ch = _chars.get(handle)
        if ch is not None:
            ch._remote_write(_connections.get(conn_handle))


ble.irq(_irq)


def config(*args, **kwargs):
    if not ble.active():
        ble.active(True)
    return ble.config(*args, **kwargs)


class Service:
    def __init__(self, uuid):
        self.uuid = uuid
        self.characteristics = []


class Characteristic:
    def __init__(self, service, uuid, read=False, write=False, write_no_response=False,
                 notify=False, indicate=False, initial=None, capture=False):
        service.characteristics.append(self)
        self.uuid = uuid
        flags = (_READ if read else 0) | (_WRITE if write else 0) | (_WRITE_NR if write_no_response else 0)
        flags |= (_NOTIFY if notify else 0) | (_INDICATE if indicate else 0)
        if (write or write_no_response) and capture:
            flags |= _CAPTURE
        self.flags = flags
        self._value_handle = None
        self._initial = initial
        if write or write_no_response:
            self._writes = deque((), 10)  # aioble's capture queue holds 10
            self._write_event = asyncio.Event()

    def _register(self, handle):
        self._value_handle = handle
        _chars[handle] = self
        if self._initial is not None:
            self.write(self._initial)
            self._initial = None

    def read(self):
        if self._value_handle is None:
            return self._initial or b""
        return ble.gatts_read(self._value_handle)

    def write(self, data, send_update=False):
        if self._value_handle is None:
            self._initial = data
        else:
            ble.gatts_write(self._value_handle, data, send_update)

    def notify(self, connection, data=None):
        if not self.flags & _NOTIFY:
            raise ValueError("Not supported")
        ble.gatts_notify(connection._conn_handle, self._value_handle, data)

    def _remote_write(self, conn):
        if self.flags & _CAPTURE:
            self._writes.append((conn, self.read()))
        else:
            self._writes.clear()
            self._writes.append(conn)
        self._write_event.set()

    async def written(self, timeout_ms=None):
        if not hasattr(self, "_write_event"):
            return None
        while not self._writes:
            self._write_event.clear()
            await self._write_event.wait()
        return self._writes.popleft()


class BufferedCharacteristic(Characteristic):
    def __init__(self, *args, max_len=20, append=False, **kwargs):
        super().__init__(*args, **kwargs)
        self._max_len = max_len
        self._append = append

    def _register(self, handle):
        super()._register(handle)
        ble.gatts_set_buffer(handle, self._max_len, self._append)


def register_services(*services):
    if not ble.active():
        ble.active(True)
    _chars.clear()
    handles = ble.gatts_register_services(
        tuple((s.uuid, tuple((c.uuid, c.flags & 0xFFFF) for c in s.characteristics)) for s in services)
    )
    for s, hs in zip(services, handles):
        for c, h in zip(s.characteristics, hs):
            c._register(h)


async def advertise(interval_us, adv_data=None, resp_data=None, connectable=True, limited_disc=False,
                    br_edr=False, name=None, services=None, appearance=0, manufacturer=None, timeout_ms=None):
    global _connect_event
    if not ble.active():
        ble.active(True)
    if not adv_data and not resp_data:
        raise NotImplementedError("the fake only takes prebuilt payloads")
    _connect_event = _connect_event or asyncio.Event()
    ble.gap_advertise(interval_us, adv_data=adv_data, resp_data=resp_data, connectable=connectable)
    try:
        while not _pending:
            _connect_event.clear()
            await _connect_event.wait()
        return _pending.pop(0)
    except asyncio.CancelledError:
        ble.gap_advertise(None)  # like aioble: stops advertising and returns None


def stop():
    ble.active(False)
    ble.advertising = None
    _chars.clear()


def _reset():
    # Between tests: a fresh stack, as after a reboot.
    global _connect_event
    ble.reset()
    ble.irq(_irq)
    _chars.clear()
    _connections.clear()
    del _pending[:]
    _connect_event = None
