#!/usr/bin/env python3
# A BLE central on Bumble for the board's GATT service: scan for it, dump the
# characteristics, read one, write Motors / WiFi Config / ST Cmd, or watch the
# notifications, over any Bumble HCI transport (the simulator's second
# virtual controller, or a USB Bluetooth adapter near a real board). The
# tests use the same Central and Client classes.
import argparse
import asyncio
import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(_HERE), "lib"))

from bumble.core import UUID, AdvertisingData  # noqa: E402
from bumble.device import Device, Peer  # noqa: E402
from bumble.hci import Address  # noqa: E402

from esp32motor import ble  # noqa: E402

KEYS = dict((c[2], c[0]) for c in ble.CHARACTERISTICS)  # UUID -> key ("motors", "st_list", ...)
LABELS = dict((c[0], c[1]) for c in ble.CHARACTERISTICS)


class Central:
    # A Bumble device that finds the board by name and connects to it: on an
    # in-process link (`link`, the tests) or an opened transport (`device`).
    def __init__(self, link=None, device=None):
        if device is None:
            from bumble.controller import Controller
            from bumble.host import Host
            from bumble.transport.common import AsyncPipeSink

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

    async def scan(self, name=ble.NAME, timeout=10, response=False):
        # The first advertisement (not a scan response) naming the board;
        # response=True: (advertisement, its scan response or None).
        found = asyncio.get_running_loop().create_future()
        got = {}

        def on_adv(adv):
            if found.done():
                return
            if adv.is_scan_response:
                if "adv" in got and adv.address == got["adv"].address:
                    found.set_result((got["adv"], adv))
                return
            if adv.data.get(AdvertisingData.COMPLETE_LOCAL_NAME) == name:
                got["adv"] = adv
                if not response:
                    found.set_result(adv)

        self.device.on("advertisement", on_adv)
        await self.device.start_scanning(active=response, filter_duplicates=False)
        try:
            try:
                return await asyncio.wait_for(found, timeout)
            except asyncio.TimeoutError:
                if response and "adv" in got:
                    return got["adv"], None
                raise
        finally:
            self.device.remove_listener("advertisement", on_adv)
            await self.device.stop_scanning()

    async def connect(self, mtu=None, name=ble.NAME):
        adv = await self.scan(name)
        conn = self.connection = await self.device.connect(adv.address)
        peer = Peer(conn)
        if mtu:
            await peer.request_mtu(mtu)
        return Client(peer, conn)

    def close(self):
        if self._controller is not None:
            self._link.remove_controller(self._controller)


class Client:
    # The board's service on one connection, characteristics by key.
    def __init__(self, peer, conn):
        self.peer = peer
        self.connection = conn
        self.service = None
        self.chars = {}
        self.notified = {}

    async def discover(self):
        await self.peer.discover_services([UUID(ble.SERVICE_UUID)])
        services = self.peer.get_services_by_uuid(UUID(ble.SERVICE_UUID))
        if len(services) != 1:
            raise RuntimeError("the board's service %s not found" % ble.SERVICE_UUID)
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

    async def subscribe(self, key, on_value=None):
        got = self.notified.setdefault(key, [])

        def put(v):
            got.append(bytes(v))
            if on_value:
                on_value(key, bytes(v))

        await self.chars[key].subscribe(put)
        return got

    async def disconnect(self):
        await self.connection.disconnect()


# --- the command line ------------------------------------------------------
READABLE = ("motors", "battery", "st_list", "st_state")


def decode(key, v):
    # A characteristic's value as the API reference describes it.
    if key == "motors":
        return "motors: " + " ".join("%s=%d" % (m, b - 256 if b > 127 else b) for m, b in zip("abcd", v))
    if key == "battery":
        return "battery: %d%%, %d mV" % (v[0], v[1] << 8 | v[2]) if len(v) == 3 else "battery: " + v.hex()
    if key == "st_list":
        return "st list: " + (" ".join(str(b) for b in v if b) or "none")
    if key == "st_state" and len(v) == 8:
        return "st state: id %d, error 0x%02x, position %d, load %d, voltage %d, temperature %d" % (
            v[0], v[1], v[2] | v[3] << 8, v[4] | v[5] << 8, v[6], v[7])
    return "%s: %s" % (key, v.hex(" "))


def motor_bytes(words):
    if not 2 <= len(words) <= 4:
        raise SystemExit("ble_central: motors takes 2 to 4 powers (-100..100)")
    try:
        vals = [int(w) for w in words]
    except ValueError:
        raise SystemExit("ble_central: motor powers are integers -100..100")
    return bytes((v + 256) % 256 for v in vals + [0] * (4 - len(vals)))


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description="A BLE central for the ESP32 Motor board (or the simulator) over a Bumble HCI transport.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="""actions:
  scan                   the board's advertisement and scan response (name, address, service UUID)
  dump                   every characteristic of the service, readable ones with their value
  read KEY               one value: motors, battery, st_list or st_state
  motors A B [C D]       write Motors (-100..100 each; C and D default to 0)
  wifi SSID [PASSWORD]   write WiFi Config (SSID\\0PASSWORD)
  st HEX                 write a 6-byte ST Cmd frame, e.g. 040100000000 pings id 1
  watch                  print Motors and ST List notifications (Ctrl-C ends)

examples (the simulator's recipe in the README):
  .venv/bin/python tools/ble_central.py tcp-client:127.0.0.1:9001 scan
  .venv/bin/python tools/ble_central.py tcp-client:127.0.0.1:9001 motors 30 -30 --hold 2

After the action the central disconnects; a board with ble_disconnect_stop on (the
default) then stops its motors, so --hold keeps the connection that many seconds.""")
    p.add_argument("transport", help="Bumble HCI transport, e.g. tcp-client:127.0.0.1:9001 or usb:0")
    p.add_argument("action", choices=("scan", "dump", "read", "motors", "wifi", "st", "watch"))
    p.add_argument("args", nargs="*", help="the action's arguments")
    p.add_argument("--name", default=ble.NAME, help="the advertised name to look for (default %(default)r)")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to find the board (default 10)")
    p.add_argument("--hold", type=float, default=0.0, help="seconds to stay connected after the action")
    return p.parse_args(argv)


async def act(args, central, out):
    if args.action == "scan":
        adv, rsp = await central.scan(args.name, args.timeout, response=True)
        out("found %r at %s (rssi %s)" % (args.name, adv.address, adv.rssi))
        uuids = []
        if rsp is not None:
            for kind in (AdvertisingData.COMPLETE_LIST_OF_128_BIT_SERVICE_CLASS_UUIDS,
                         AdvertisingData.INCOMPLETE_LIST_OF_128_BIT_SERVICE_CLASS_UUIDS):
                uuids += [str(u) for u in (rsp.data.get(kind) or [])]
        out("scan response: " + (", ".join(uuids) if uuids else "none" if rsp is None else rsp.data.to_string()))
        return
    client = await (await asyncio.wait_for(central.connect(name=args.name), args.timeout + 10)).discover()
    try:
        a, w = args.action, args.args
        if a == "dump":
            for c in client.service.characteristics:
                key = KEYS.get(str(c.uuid), str(c.uuid))
                line = "%s %s %s" % (c.uuid, LABELS.get(key, key), c.properties)
                if key in READABLE:
                    line += ": " + decode(key, await client.read(key)).split(": ", 1)[1]
                out(line)
        elif a == "read":
            if len(w) != 1 or w[0].replace("-", "_") not in READABLE:
                raise SystemExit("ble_central: read takes one of " + ", ".join(READABLE))
            key = w[0].replace("-", "_")
            out(decode(key, await client.read(key)))
        elif a == "motors":
            data = motor_bytes(w)
            await client.write("motors", data)
            out("wrote Motors: " + data.hex(" "))
            out(decode("motors", await client.read("motors")))
        elif a == "wifi":
            if not 1 <= len(w) <= 2:
                raise SystemExit("ble_central: wifi takes SSID [PASSWORD]")
            await client.write("wifi", w[0].encode() + (b"\0" + w[1].encode() if len(w) > 1 else b""))
            out("wrote WiFi Config for %r" % w[0])
        elif a == "st":
            try:
                frame = bytes.fromhex("".join(w))
            except ValueError:
                frame = b""
            if len(frame) != 6:
                raise SystemExit("ble_central: st takes 6 bytes in hex, e.g. 040100000000")
            await client.write("st_cmd", frame)
            out("wrote ST Cmd: " + frame.hex(" "))
            if frame[0] == 5:  # refreshes ST State
                out(decode("st_state", await client.read("st_state")))
            elif frame[0] == 6:
                out(decode("st_list", await client.read("st_list")))
        elif a == "watch":
            for key in ("motors", "st_list"):
                await client.subscribe(key, lambda k, v: out(decode(k, v)))
            out("watching Motors and ST List (Ctrl-C ends)")
            await asyncio.sleep(args.hold or 1e9)
        if args.hold and a != "watch":
            out("holding the connection for %g s" % args.hold)
            await asyncio.sleep(args.hold)
    finally:
        await client.disconnect()
        out("disconnected")


async def main_async(args, out=print):
    from bumble.transport import open_transport

    try:
        t = await open_transport(args.transport)
    except Exception as e:  # Bumble raises several kinds for a bad name or a closed port
        raise SystemExit("ble_central: cannot open %s (%s)" % (args.transport, e))
    try:
        dev = Device.with_hci("ble-central", Address("C0:98:E5:49:00:0A"), t.source, t.sink)
        central = await Central(device=dev).start()
        try:
            await act(args, central, lambda line: out(line, flush=True) if out is print else out(line))
        except asyncio.TimeoutError:
            raise SystemExit("ble_central: no %r advertising within %g s" % (args.name, args.timeout))
    finally:
        await t.close()


def main(argv=None):
    args = parse_args(argv)
    try:
        asyncio.run(main_async(args))
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
