# The firmware's GATT service over a real BLE host stack (Bumble) on an
# in-process virtual link: scan, connect, discover, every write/read/notify
# path, the rejections and the disconnect failsafe.
import asyncio

import pytest
from bumble.att import ATT_READ_NOT_PERMITTED_ERROR, ATT_WRITE_NOT_PERMITTED_ERROR, ATT_Error
from bumble.core import UUID
from bumble.gatt import Characteristic

from support.ble_rig import Rig, run
from esp32motor import ble

SEED = {
    # key: (UUID, properties) as the API reference's characteristic table
    "motors": ("E3910003-4567-4321-ABCD-ABCDEF012345", "READ|WRITE|NOTIFY"),
    "wifi": ("E3910004-4567-4321-ABCD-ABCDEF012345", "WRITE"),
    "battery": ("E3910006-4567-4321-ABCD-ABCDEF012345", "READ"),
    "st_list": ("E3910011-4567-4321-ABCD-ABCDEF012345", "READ|NOTIFY"),
    "st_cmd": ("E3910012-4567-4321-ABCD-ABCDEF012345", "WRITE"),
    "st_state": ("E3910013-4567-4321-ABCD-ABCDEF012345", "READ"),
}


def test_scan_finds_the_name_in_connectable_advertising():
    async def main():
        async with Rig() as rig:
            adv = await rig.central.scan()
            assert adv.is_connectable and not adv.is_directed
            assert adv.data_bytes == ble.adv_payload()
            assert adv.data.get(0x01) == 0x06  # LE General Discoverable, BR/EDR not supported
            # the virtual controller reports every PDU as connectable, so
            # check what the board asked its controller for
            props = rig.app.board.ble_binding.device.legacy_advertising_set.advertising_parameters.advertising_event_properties
            assert props.is_connectable and props.is_scannable and props.is_legacy and not props.is_directed
            assert rig.app.board.ble_binding.device.scan_response_data == ble.scan_response()

    run(main())


def test_gatt_table_matches_the_seed():
    async def main():
        async with Rig() as rig:
            c = await rig.client()
            assert str(c.service.uuid) == "E3910040-4567-4321-ABCD-ABCDEF012345"
            got = dict((k, (str(ch.uuid), str(Characteristic.Properties(ch.properties)))) for k, ch in c.chars.items())
            assert got == SEED
            # the GAP device name a central shows
            await c.peer.discover_services()
            for svc in c.peer.services:
                await svc.discover_characteristics()
            names = c.peer.get_characteristics_by_uuid(UUID.from_16_bits(0x2A00))
            assert bytes(await names[0].read_value()) == b"ESP32 Motor"

    run(main())


def test_default_values():
    async def main():
        async with Rig(servos=()) as rig:
            c = await rig.client()
            assert await c.read("motors") == bytes(4)
            assert await c.read("battery") == bytes(3)  # four_motor builds
            assert await c.read("st_list") == bytes(16)
            assert await c.read("st_state") == bytes(8)

    run(main())


def test_access_outside_the_table_is_refused():
    async def main():
        async with Rig() as rig:
            c = await rig.client()
            for key in ("wifi", "st_cmd"):
                with pytest.raises(ATT_Error) as e:
                    await c.read(key)
                assert e.value.error_code == ATT_READ_NOT_PERMITTED_ERROR
            for key in ("battery", "st_list", "st_state"):
                with pytest.raises(ATT_Error) as e:
                    await c.write(key, b"\x01\x02\x03")
                assert e.value.error_code == ATT_WRITE_NOT_PERMITTED_ERROR
            assert await c.read("battery") == bytes(3)

    run(main())


def test_motors_write_read_notify_and_rejections():
    async def main():
        async with Rig() as rig:
            c = await rig.client()
            got = await c.subscribe("motors")
            await c.write("motors", [10, 246, 0, 100])
            assert rig.app.state.motors == [10, -10, 0, 100]
            assert await c.read("motors") == bytes([10, 246, 0, 100])
            assert await rig.until(lambda: got == [bytes([10, 246, 0, 100])])
            line = [x for x in rig.logs("ble: write Motors")][-1]
            assert line == "ble: write Motors handle 0x%04x len 4: 0a f6 00 64" % c.chars["motors"].handle
            # another interface changes them: read and notify follow
            rig.app.commands.set_motor("c", "-7")
            assert await rig.until(lambda: got[-1:] == [bytes([10, 246, 249, 100])])
            assert await c.read("motors") == bytes([10, 246, 249, 100])
            # rejected writes succeed at the GATT level and change nothing
            applied = rig.app.board.bank.applied
            n = len(got)
            for bad in (b"", b"\x01", b"\x01\x02\x03", b"\x65\x00\x00\x00", b"\x00\x00\x00\x9b", b"\x80\x80\x80\x80"):
                before = len(rig.app.logs)
                await c.write("motors", bad)
                new = rig.app.logs[before:]
                assert len(new) == 2 and "Motors write rejected" in new[1], new
            assert rig.app.state.motors == [10, -10, -7, 100]
            assert rig.app.board.bank.applied == applied
            await asyncio.sleep(0.05)
            assert len(got) == n
            # longer than 4 bytes: the first four apply
            await c.write("motors", [1, 2, 3, 4, 5, 6])
            assert rig.app.state.motors == [1, 2, 3, 4]

    run(main())


def test_two_motor_build():
    async def main():
        async with Rig("two_motor", battery_mv=11720) as rig:
            c = await rig.client()
            await c.write("motors", [20, 236])
            assert rig.app.state.motors == [20, -20]
            await c.write("motors", [30, 30, 0x7F, 0x80])  # C, D ignored
            assert rig.app.state.motors == [30, 30]
            assert await c.read("motors") == bytes([30, 30, 0, 0])
            await c.write("motors", [5])
            assert rig.app.state.motors == [30, 30]
            assert await rig.until(lambda: rig.app.state.battery_mv == 11720)
            assert await c.read("battery") == bytes([57, 11720 >> 8, 11720 & 0xFF])

    run(main())


def test_wifi_config_long_write_and_rejections():
    async def main():
        async with Rig() as rig:
            c = await rig.client()  # default MTU 23: 97 bytes go as a long write
            ssid, pw = b"S" * 32, b"p" * 64
            await c.write("wifi", ssid + b"\x00" + pw)
            s = rig.app.settings
            assert (s.get("wifi_ssid"), s.get("wifi_password")) == ("S" * 32, "p" * 64)
            assert rig.app.state.flash_message == "WiFi Saved!"
            assert "p" * 8 not in "\n".join(rig.app.logs)  # the password never reaches the log
            line = rig.logs("ble: write WiFi")[-1]
            assert line.endswith("00" + " **" * 64) and "len 97" in line
            await c.write("wifi", b"My Net\x00pass word\x00\x00")
            assert (s.get("wifi_ssid"), s.get("wifi_password")) == ("My Net", "pass word")
            await c.write("wifi", b"OpenNet")
            assert (s.get("wifi_ssid"), s.get("wifi_password")) == ("OpenNet", "")
            rig.app.state.flash_message = None
            for bad in (b"", b"\x00secret", b"S" * 33, ssid + b"\x00" + pw + b"x", b"\xff\xfe\x00pw",
                        b"S" * 98, b"a\x00b\x00c"):
                before = len(rig.app.logs)
                await c.write("wifi", bad)
                assert "WiFi Config write rejected" in rig.app.logs[-1], rig.app.logs[before:]
            assert (s.get("wifi_ssid"), s.get("wifi_password")) == ("OpenNet", "")
            assert rig.app.state.flash_message is None
            # stored in flash: a new boot reads the credentials
            from esp32motor.settings import Settings

            assert Settings(rig.app.board.storage).get("wifi_ssid") == "OpenNet"

    run(main())


def test_disconnect_stops_motors_and_advertising_restarts():
    async def main():
        async with Rig() as rig:
            c = await rig.client()
            await c.write("motors", [50, 50, 50, 50])
            await c.disconnect()
            assert await rig.until(lambda: rig.app.state.motors == [0, 0, 0, 0])
            assert rig.app.state.last_stop == "ble disconnect"
            assert "motors stopped: ble disconnect" in rig.app.logs
            # a new connection without a reboot
            c = await rig.client()
            await c.write("motors", [236, 0, 0, 20])
            assert await c.read("motors") == bytes([236, 0, 0, 20])
            # the setting turns the failsafe off
            rig.app.settings.update({"ble_disconnect_stop": False})
            await c.disconnect()
            assert await rig.until(lambda: len(rig.logs("ble: disconnected")) == 2)
            assert rig.app.state.motors == [-20, 0, 0, 20]
            c = await rig.client()
            assert await c.read("motors") == bytes([236, 0, 0, 20])
            assert rig.app.board.resets == 0

    run(main())


def test_console_and_ble_see_each_other():
    from esp32motor.console.table import execute

    async def main():
        async with Rig() as rig:
            c = await rig.client()
            got = await c.subscribe("motors")
            # console -> BLE: the read and a notification follow
            assert await execute(rig.app, b"m 40") == ["motors: a=40 b=40 c=40 d=40"]
            assert await c.read("motors") == bytes([40] * 4)
            assert await rig.until(lambda: got[-1:] == [bytes([40] * 4)])
            await execute(rig.app, b"mb -3")
            assert await c.read("motors") == bytes([40, 253, 40, 40])
            # BLE -> console
            await c.write("motors", [1, 2, 3, 4])
            lines = await execute(rig.app, b"status")
            assert "  motors: a=1 b=2 c=3 d=4" in lines, lines
            assert any("boot mode ble, active ble" in x for x in lines), lines
            # a console value BLE would reject is rejected there too, and nothing changes
            assert (await execute(rig.app, b"m 101"))[0].startswith("error:")
            assert await c.read("motors") == bytes([1, 2, 3, 4])
            # WiFi credentials stored over BLE: the console's `wi` finds them
            await c.write("wifi", b"Lab Net\x00pw 1")
            assert rig.app.settings.get("wifi_ssid") == "Lab Net"
            assert await execute(rig.app, b"wi") == ["radio: wifi boot mode stored, rebooting"]
            assert rig.app.settings.get("radio_mode") == "wifi"

    run(main())


def test_wifi_failure_falls_back_to_ble_after_10_s():
    async def main():
        settings = {"radio_mode": "wifi", "wifi_ssid": "Home", "wifi_password": "pw"}
        async with Rig(settings=settings, manual=True, wifi_fail=True) as rig:
            adv = await rig.central.scan()
            assert adv.data_bytes == ble.adv_payload()
            assert rig.app.state.radio_active == "ble-fallback"
            logs = rig.app.logs
            assert logs.index("wifi: no IP after 10 s") < logs.index("radio: BLE advertising for this boot (boot mode stays wifi)")
            assert rig.app.board.wlan_obj.connect_ms < 10000 <= rig.app.board.ticks_ms()
            c = await rig.client()
            await c.write("motors", [9, 9, 9, 9])
            assert rig.app.state.motors == [9, 9, 9, 9]
            assert rig.app.settings.get("radio_mode") == "wifi"  # the next boot tries WiFi again

    run(main())
