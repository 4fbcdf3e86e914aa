# BLE and HTTP on one board: what one interface sets, the other reads (and
# BLE subscribers are notified), and the radio decides which is reachable.
import asyncio
import json
import urllib.error
import urllib.request

from support.ble_rig import Rig, run
from support.sim_proc import free_port


async def get(rig, path):
    url = "http://127.0.0.1:%d%s" % (rig.app.board.http_port, path)

    def fetch():
        try:
            with urllib.request.urlopen(url, timeout=5) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    return await asyncio.to_thread(fetch)


async def http_up(rig):
    assert await rig.until(lambda: any(x.startswith("HTTP on ") for x in rig.app.logs))


def test_http_and_ble_see_each_other():
    async def main():
        async with Rig(http_port=free_port()) as rig:
            rig.app.start_http()  # both front ends on one board, to compare them
            await http_up(rig)
            c = await rig.client()
            got = await c.subscribe("motors")
            # HTTP -> BLE
            assert await get(rig, "/motors?a=50&c=-25") == (200, {"a": 50, "b": None, "c": -25, "d": None})
            assert await c.read("motors") == bytes([50, 0, 231, 0])
            assert await rig.until(lambda: got[-1:] == [bytes([50, 0, 231, 0])])
            # BLE -> HTTP
            await c.write("motors", [1, 255, 100, 156])
            status, body = await get(rig, "/state")
            assert status == 200 and body["motors"] == {"a": 1, "b": -1, "c": 100, "d": -100}
            assert body["radio"]["active"] == "ble"
            # the same value is refused on both, and nothing changes
            status, body = await get(rig, "/motor/a/101")
            assert status == 400 and body["error"] == "Power must be between -100 and 100"
            await c.write("motors", [101, 0, 0, 0])
            assert "Motors write rejected: Power must be between -100 and 100" in rig.app.logs[-1]
            assert await c.read("motors") == bytes([1, 255, 100, 156])
            # a BLE disconnect stops what HTTP started
            await get(rig, "/motors?b=30")
            await c.disconnect()
            assert await rig.until(lambda: rig.app.state.motors == [0, 0, 0, 0])
            status, body = await get(rig, "/state")
            assert body["motors"] == {"a": 0, "b": 0, "c": 0, "d": 0} and body["last_stop"] == "ble disconnect"

    run(main())


def test_two_motor_battery_matches_http():
    async def main():
        async with Rig("two_motor", http_port=free_port(), battery_mv=11720) as rig:
            rig.app.start_http()
            await http_up(rig)
            c = await rig.client()
            assert await rig.until(lambda: rig.app.state.battery_mv == 11720)
            status, body = await get(rig, "/battery")
            frame = await c.read("battery")
            assert frame[0] == body["percentage"] == 57
            assert (frame[1] << 8) | frame[2] == body["voltage_mv"] == 11720

    run(main())


def test_wifi_mode_serves_http_and_does_not_advertise():
    async def main():
        settings = {"radio_mode": "wifi", "wifi_ssid": "Home", "wifi_password": "pw"}
        async with Rig(settings=settings, http_port=free_port()) as rig:
            await http_up(rig)
            status, body = await get(rig, "/state")
            assert body["radio"] == {"mode": "wifi", "active": "wifi", "wifi": "connected", "ip": "127.0.0.1"}
            assert rig.app.board.ble_binding is None  # BLE never started
            try:
                await rig.central.scan(timeout=1)
                raise AssertionError("advertising in WiFi mode")
            except asyncio.TimeoutError:
                pass
            # /radio/ble stores BLE and reboots
            assert await get(rig, "/radio/ble") == (200, {"ok": True, "mode": "ble", "rebooting": True})
            assert await rig.until(lambda: rig.task.done())
            assert rig.app.exit_reason == "reboot" and rig.app.settings.get("radio_mode") == "ble"

    run(main())
