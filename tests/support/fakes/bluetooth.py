# Stand-in for MicroPython's `bluetooth` module (tests only): the calls
# aioble makes on bluetooth.BLE(), plus a test-side central that connects,
# writes, reads and subscribes the way a phone would over NimBLE.
_DEFAULT_BUFFER = 20  # NimBLE's per-attribute buffer unless gatts_set_buffer grows it


class UUID:
    def __init__(self, value):
        if isinstance(value, int):
            self.text = "%04X" % value
        else:
            self.text = str(value).upper()
            if len(self.text.replace("-", "")) != 32:
                raise ValueError("invalid UUID")

    def __eq__(self, other):
        return isinstance(other, UUID) and other.text == self.text

    def __hash__(self):
        return hash(self.text)

    def __repr__(self):
        return "UUID('%s')" % self.text


class _BLE:
    def __init__(self):
        self.reset()

    def reset(self):
        self._active = False
        self.cfg = {}
        self.irq_handler = None
        self.services = None
        self.values = {}       # value handle -> bytes
        self.buffers = {}      # value handle -> capacity
        self.flags = {}        # value handle -> flags
        self.uuids = {}        # value handle -> UUID
        self.advertising = None  # (interval_us, adv_data, resp_data, connectable)
        self.adverts = []
        self.subscribed = set()  # value handles the central subscribed to
        self.notifications = []  # (handle, bytes) the central received
        self.conn_handle = None
        self._next_conn = 1

    # --- the bluetooth.BLE() API ----------------------------------------
    def active(self, on=None):
        if on is None:
            return self._active
        self._active = bool(on)

    def config(self, *names, **kw):
        if kw:
            self.cfg.update(kw)
            return None
        return self.cfg.get(names[0])

    def irq(self, handler):
        self.irq_handler = handler

    def gatts_register_services(self, services):
        self.services = services
        out = []
        handle = 1
        for uuid, chars in services:
            handle += 1  # the service declaration
            hs = []
            for ch in chars:
                handle += 2  # declaration + value
                self.values[handle] = b""
                self.buffers[handle] = _DEFAULT_BUFFER
                self.flags[handle] = ch[1]
                self.uuids[handle] = ch[0]
                hs.append(handle)
                if ch[1] & 0x30:
                    handle += 1  # CCCD
            out.append(tuple(hs))
        return tuple(out)

    def gatts_write(self, handle, data, send_update=False):
        self.values[handle] = bytes(data)
        if send_update and self.conn_handle is not None and handle in self.subscribed:
            self.notifications.append((handle, bytes(data)))

    def gatts_read(self, handle):
        return self.values[handle]

    def gatts_set_buffer(self, handle, length, append=False):
        self.buffers[handle] = length

    def gatts_notify(self, conn_handle, handle, data=None):
        if handle in self.subscribed:
            self.notifications.append((handle, self.values[handle] if data is None else bytes(data)))

    def gap_advertise(self, interval_us, adv_data=None, resp_data=None, connectable=True):
        if interval_us is None:
            self.advertising = None
            return
        self.advertising = (interval_us, bytes(adv_data or b""), bytes(resp_data or b""), connectable)
        self.adverts.append(self.advertising)

    def gap_disconnect(self, conn_handle):
        self.central_disconnect()

    # --- the central, driven by tests -----------------------------------
    def central_connect(self, addr=b"\xc0\x98\xe5\x49\x00\x01"):
        assert self.advertising is not None and self.advertising[3], "not advertising connectable"
        self.advertising = None  # a connection ends legacy advertising
        self.conn_handle = self._next_conn
        self._next_conn += 1
        self.subscribed = set()
        self.irq_handler(1, (self.conn_handle, 0, addr))  # _IRQ_CENTRAL_CONNECT
        return self.conn_handle

    def central_write(self, handle, data):
        # NimBLE copies at most the buffer's capacity into the attribute.
        assert self.flags[handle] & 0x0C, "characteristic is not writable"
        self.values[handle] = bytes(data)[: self.buffers[handle]]
        self.irq_handler(3, (self.conn_handle, handle))  # _IRQ_GATTS_WRITE

    def central_read(self, handle):
        assert self.flags[handle] & 0x02, "characteristic is not readable"
        return self.values[handle]

    def central_subscribe(self, handle):
        assert self.flags[handle] & 0x10, "characteristic cannot notify"
        self.subscribed.add(handle)

    def central_disconnect(self):
        conn, self.conn_handle = self.conn_handle, None
        self.irq_handler(2, (conn, 0, b"\x00" * 6))  # _IRQ_CENTRAL_DISCONNECT


_ble = _BLE()


def BLE():
    return _ble  # a singleton, as on the board
