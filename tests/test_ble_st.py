# ST3215 bus servos over BLE (Bumble, in-process link) on the simulated bus:
# every ST Cmd opcode, ST List notifications and the ST State frame.
from support.ble_rig import Rig, goal, run
from esp32motor import ble


def test_st_commands_over_ble():
    async def main():
        async with Rig(servos=(1, 2, 3)) as rig:
            c = await rig.client()
            ids = await c.subscribe("st_list")
            await rig.until(lambda: rig.app.state.st_ids == [1, 2, 3])
            # rescan with the 0 defaults (1..20): ST List updated before the write answers
            await c.write("st_cmd", [0x06, 0, 0, 0, 0, 0])
            assert await c.read("st_list") == bytes([1, 2, 3] + [0] * 13)
            assert await rig.until(lambda: ids and ids[-1] == bytes([1, 2, 3] + [0] * 13))
            n = len(ids)
            await c.write("st_cmd", [0x06, 2, 3, 0, 0, 0])
            assert await c.read("st_list") == bytes([2, 3] + [0] * 14)
            assert await rig.until(lambda: len(ids) == n + 1)
            await c.write("st_cmd", [0x06, 0, 0, 0, 0, 0])
            # move one: position 2048 at speed 1000
            await c.write("st_cmd", [0x01, 2, 0x00, 0x08, 0xE8, 0x03])
            bus = rig.app.board.stbus
            assert await rig.until(lambda: goal(bus.servos[2]) == 2048)
            # state refresh
            await c.write("st_cmd", [0x05, 2, 0, 0, 0, 0])
            frame = await c.read("st_state")
            assert frame[0] == 2 and frame[1] == 0
            sid, err, pos, load, volt, temp = rig.app.state.st_state
            assert frame == ble.frame(ble.ST_STATE, (sid, err, pos, load, volt, temp))
            # no answer: error byte 0xFF
            await c.write("st_cmd", [0x05, 9, 0, 0, 0, 0])
            assert (await c.read("st_state"))[:2] == bytes([9, 0xFF])
            # ping, torque, move all discovered, set id
            await c.write("st_cmd", [0x04, 3, 0, 0, 0, 0])
            assert "ok" in rig.logs("ble: st ping 3")[-1]
            await c.write("st_cmd", [0x02, 1, 0, 0, 0, 0])
            assert await rig.until(lambda: not bus.servos[1].torque())
            await c.write("st_cmd", [0x07, 0xD0, 0x07, 0xF4, 0x01, 50])
            assert await rig.until(lambda: all(goal(bus.servos[i]) == 2000 for i in (1, 2, 3)))
            await c.write("st_cmd", [0x03, 3, 7, 0, 0, 0])
            assert await c.read("st_list") == bytes([1, 2, 7] + [0] * 13)
            # rejections: wrong length, unknown opcode, bad id
            before = list(rig.app.state.st_ids), rig.app.state.st_state
            for bad in (b"\x06\x00\x00\x00\x00", b"\x06" + bytes(6), b"", bytes([0x08, 1, 0, 0, 0, 0]),
                        bytes([0x00] * 6), bytes([0x01, 0, 0, 0, 0, 0]), bytes([0x01, 1, 0x00, 0x10, 0, 0])):
                await c.write("st_cmd", bad)
                assert "ST Cmd write rejected" in rig.app.logs[-1], rig.app.logs[-3:]
            assert (list(rig.app.state.st_ids), rig.app.state.st_state) == before

    run(main())


def test_rescan_from_another_interface_notifies_st_list():
    from esp32motor.console.table import execute

    async def main():
        async with Rig(servos=(4, 5)) as rig:
            c = await rig.client()
            ids = await c.subscribe("st_list")
            await rig.until(lambda: rig.app.state.st_ids == [4, 5])
            n = len(ids)
            await execute(rig.app, b"st scan 5 9")
            assert await rig.until(lambda: len(ids) == n + 1)
            assert ids[-1] == bytes([5] + [0] * 15)
            # the same list again is still a rescan: notified again
            await execute(rig.app, b"st scan 5 9")
            assert await rig.until(lambda: len(ids) == n + 2)

    run(main())
