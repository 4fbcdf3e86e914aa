# Secrets: a unique WiFi password stored over serial and another over BLE;
# then every byte the simulator printed, every console answer, every BLE
# read and every HTTP response is searched, and neither password is found.
import asyncio
import os
import subprocess
import sys
import uuid

from bumble.device import Device
from bumble.hci import Address
from bumble.transport import open_transport

from ble_central import Central
from support.sim_proc import ROOT, Sim, free_port, wait_port


def test_password_is_never_shown(tmp_path, runtime):
    serial_pw = "ser-" + uuid.uuid4().hex
    ble_pw = "ble-" + uuid.uuid4().hex
    token = "tok-" + uuid.uuid4().hex
    board_port, client_port = free_port(), free_port()
    ctl = subprocess.Popen([sys.executable, "-m", "bumble.apps.controllers", "tcp-server:127.0.0.1:%d" % board_port,
                            "tcp-server:127.0.0.1:%d" % client_port], cwd=ROOT, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    seen = []  # every answer a client got
    sim = None
    try:
        wait_port(board_port)
        wait_port(client_port)
        # BLE on the host is Bumble (CPython): under the MicroPython unix port
        # the board boots into WiFi and the serial and HTTP halves run.
        ble_too = runtime == "cpython"
        radio = ("--radio", "ble", "--ble", "tcp-client:127.0.0.1:%d" % board_port) if ble_too else ()
        sim = Sim(tmp_path, *radio, http=False, runtime=runtime)
        sim.wait_for("radio: BLE mode" if ble_too else "HTTP on")
        # over serial: the password, then every command that shows settings or state
        assert sim.say("wifi homenet " + serial_pw).startswith("wifi: credentials saved for 'homenet'")
        for line in ("get", "get wifi_password", "status", "help", "set api_token " + token, "get api_token",
                     "set wifi_password", "wifi homenet " + serial_pw):
            seen.append(sim.say(line))
        seen.extend(sim.answers())

        async def ble():
            t = await open_transport("tcp-client:127.0.0.1:%d" % client_port)
            try:
                dev = Device.with_hci("central", Address("C0:98:E5:49:00:07"), t.source, t.sink)
                central = await Central(device=dev).start()
                c = await (await central.connect()).discover()
                await c.write("wifi", b"homenet2\x00" + ble_pw.encode())
                for key in ("motors", "battery", "st_list", "st_state"):
                    seen.append(repr(await c.read(key)))
                await c.disconnect()
            finally:
                await t.close()

        if ble_too:
            asyncio.run(asyncio.wait_for(ble(), 60))
            sim.wait_for("ble: write WiFi Config")
            # then WiFi mode: every HTTP endpoint that reads back settings or state
            assert sim.say("wi").startswith("radio: wifi boot mode stored")
        sim.wait_for("HTTP on http://127.0.0.1:%d/" % sim.port, timeout=30)
        auth = {"Authorization": "Bearer " + token}
        for path in ("/", "/health", "/config", "/state", "/settings", "/settings?wifi_password=x",
                     "/settings?hostname=robot", "/battery", "/st", "/nope", "/settings?token=" + token):
            status, body = sim.get(path, auth)
            seen.append(repr(body))
        assert sim.get("/settings", auth)[1]["wifi_password"] == "********"
    finally:
        if sim is not None:
            sim.stop()
        ctl.terminate()
        ctl.wait(10)
    printed = sim.printed()
    assert b"homenet2" in printed or not ble_too  # the scenario did run
    assert b"********" in printed
    for pw in (serial_pw, ble_pw):
        assert pw.encode() not in printed, pw
        assert not any(pw in text for text in seen), pw
    # the console never echoes (pipe) and the log masks the BLE write's password bytes
    assert token.encode() not in printed.replace(("set api_token " + token).encode(), b"")
    assert os.path.exists(os.path.join(str(tmp_path), "settings.json"))
