# Updates end to end on the simulator, through its real HTTP server and
# tools/ota.py: a good bundle installs and the board reboots into it; a
# bundle that crashes, or never serves, rolls back by itself; a firmware
# image goes into the simulated OTA partitions and boots on probation.
import json
import os

import pytest

from esp32motor import VERSION
from support.ota_sim import KEY, boots, edit, ota_tool, start, state_dir, tree, wait_boots
from simulator.flash import SimFlash, make_image


def status(sim):
    code, s = sim.get("/ota")
    assert code == 200, s
    return s


def test_good_bundle_installs_and_reboots_into_it(tmp_path, runtime):
    sim = start(state_dir(tmp_path), runtime=runtime)
    try:
        code, out, err = ota_tool(sim.port, "--key", KEY, "--lib", tree(tmp_path, "0.2.0"))
        assert code == 0, out + err
        assert "sending bundle 0.2.0 for four_motor" in out
        assert "# done: the board runs 0.2.0 (healthy)" in out
        assert "100%" in err  # the progress bar
        s = status(sim)
        assert (s["version"], s["probation"], s["app"], s["rollback"]) == ("0.2.0", False, "app1", "bundle")
        assert s["last_result"] == "ok: bundle 0.2.0 is healthy (was %s)" % VERSION
        log = sim.log()
        assert "simulator: reset into new code" in log and "ota: version 0.2.0 passed probation" in log
        assert sim.get("/state")[1]["version"] == "0.2.0"
        assert sim.say("status").startswith("status:")
        # An older one is refused without --force, and nothing changes.
        code, out, err = ota_tool(sim.port, "--key", KEY)
        assert code == 1 and "older than the running 0.2.0" in err, out + err
        assert status(sim)["version"] == "0.2.0"
        # A forced rollback returns to the deployed app.
        assert sim.get("/ota/rollback")[0] == 200
        wait_boots(sim, 3)
        assert (status(sim)["version"], status(sim)["app"]) == (VERSION, "deployed")
    finally:
        sim.stop()


def test_a_bundle_that_crashes_on_start_rolls_back(tmp_path, runtime):
    def crash(pkg):
        edit(os.path.join(pkg, "app.py"), "    async def run(self):\n",
             "    async def run(self):\n        raise RuntimeError('broken update')\n")

    sim = start(state_dir(tmp_path), runtime=runtime)
    try:
        code, out, err = ota_tool(sim.port, "--key", KEY, "--lib", tree(tmp_path, "0.3.0", crash))
        assert code == 1, out + err
        assert "rolled back from 0.3.0 to %s" % VERSION in err
        log = sim.log()
        # (MicroPython's repr of an exception keeps the tuple's comma: ('broken update',))
        assert "ota: the update failed on probation (RuntimeError('broken update'" in log
        s = status(sim)
        assert (s["version"], s["probation"], s["app"]) == (VERSION, False, "deployed")
        assert s["last_result"].startswith("rolled back from 0.3.0")
        assert sim.get("/motor/a/10")[0] == 200  # the old app drives again
    finally:
        sim.stop()


def test_a_bundle_that_never_serves_rolls_back(tmp_path, runtime):
    def mute(pkg):
        # HTTP comes up but the app never says it serves, and gives up soon
        edit(os.path.join(pkg, "http", "server.py"), "        app.serving()\n", "")
        edit(os.path.join(pkg, "ota", "status.py"), "PROBATION_MS = const(60000)", "PROBATION_MS = const(8000)")

    sim = start(state_dir(tmp_path), runtime=runtime)
    try:
        # The tool gives up waiting while the update is still on probation:
        # /state, the console and the OLED say so.
        code, out, err = ota_tool(sim.port, "--key", KEY, "--lib", tree(tmp_path, "0.4.0", mute), "--wait", "2")
        assert code == 1, out + err
        wait_boots(sim, 2)
        code, st = sim.get("/state")
        assert (code, st["version"], st["probation"]) == (200, "0.4.0", True), st
        for line, said in (("status", "firmware: esp32motor 0.4.0 (on probation after an update)"),
                           ("ota status", "version: 0.4.0 (on probation after an update)"),
                           ("screen", "v0.4.0 probation")):  # the OLED's third row
            sim.say(line)
            sim.wait_for(said, where="out")
        wait_boots(sim, 3)
        assert "ota: version 0.4.0 did not reach serving within 8 s, rolling back" in sim.log()
        s = status(sim)
        assert (s["version"], s["app"]) == (VERSION, "deployed")
        assert "did not reach serving" in s["last_result"]
    finally:
        sim.stop()


def test_refused_uploads_and_dry_run(tmp_path, runtime):
    state = state_dir(tmp_path, api_token="tok")
    sim = start(state, runtime=runtime)
    before = sorted(os.listdir(state))
    try:
        code, out, err = ota_tool(sim.port, "--key", KEY)
        assert code != 0 and "API token" in out + err
        code, out, err = ota_tool(sim.port, "--key", "wrong", "--token", "tok", "--lib", tree(tmp_path, "0.2.0"))
        assert code == 1 and "refused (403): Bad signature" in err, out + err
        code, out, err = ota_tool(sim.port, "--key", KEY, "--token", "tok", "--motors", "two")
        assert code == 1 and "Built for two_motor, this board runs four_motor" in err
        code, out, err = ota_tool(sim.port, "--key", KEY, "--token", "tok", "--dry-run")
        assert code == 0 and "# dry run: nothing was sent" in out
        assert "file " in out and "sig <hmac-sha256>" in out and KEY not in out
        assert sorted(os.listdir(state)) == before and "ota" not in before
        assert boots(sim) == 1
        code, s = sim.get("/ota", headers={"Authorization": "Bearer tok"})
        assert (code, s["version"], s["app"]) == (200, VERSION, "deployed")
        assert KEY not in sim.log()  # the key is never logged or served
        code, st = sim.get("/settings", headers={"Authorization": "Bearer tok"})
        assert st["ota_key"] == "********"
    finally:
        sim.stop()


def test_firmware_image_on_the_simulated_partitions(tmp_path, runtime):
    state = state_dir(tmp_path)
    image = os.path.join(str(tmp_path), "firmware-four.bin")
    with open(image, "wb") as f:
        f.write(make_image("v1.28.0", size=200 * 1024))
    sim = start(state, runtime=runtime)
    try:
        assert status(sim)["partition"] == {"running": "ota_0", "boot": "ota_0"}
        code, out, err = ota_tool(sim.port, "--key", KEY, "--firmware", image)
        assert code == 0, out + err
        assert "sending firmware %s for four_motor" % VERSION in out
        s = status(sim)
        assert s["partition"] == {"running": "ota_1", "boot": "ota_1"} and not s["probation"]
        assert s["last_result"].startswith("ok: firmware")
        with open(os.path.join(state, "flash", "otadata.json")) as f:
            assert json.load(f)["state"]["ota_1"] == "valid"  # marked once it served
        with open(image, "rb") as f:
            assert SimFlash(state).read("ota_1", 0, 200 * 1024) == f.read()
        # Roll back: the old partition boots on probation and is marked valid again.
        assert sim.get("/ota/rollback")[1]["to"] == "ota_0"
        wait_boots(sim, 3)
        sim.wait_for("passed probation")
        assert status(sim)["partition"] == {"running": "ota_0", "boot": "ota_0"}
    finally:
        sim.stop()


def test_a_bundle_for_a_micropython_board_holds_mpy_files(tmp_path):
    # What a stock MicroPython board gets: the deploy tool's pinned mpy-cross
    # output (.mpy v6) and the page, each signed with its size and hash.
    import importlib.util
    import hashlib

    from support.sim_proc import ROOT

    spec = importlib.util.spec_from_file_location("ota_tool", os.path.join(ROOT, "tools", "ota.py"))
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    head, parts, version = tool.make_bundle(KEY, tree(tmp_path, "0.5.0"), 6, "two_motor")
    lines = head.decode().splitlines()
    assert lines[0] == "ESP32MOTOR-OTA 1" and lines[1].startswith("sig ")
    assert lines[2:6] == ["kind bundle", "version 0.5.0", "motor_mode two_motor", "mpy 6"]
    files = [ln.split() for ln in lines if ln.startswith("file ")]
    names = [f[3] for f in files]
    assert "esp32motor/app.mpy" in names and "esp32motor/http/ui.html" in names
    assert not [n for n in names if n.endswith(".py")]
    for (_, size, sha, name), (local, n) in zip(files, parts):
        with open(local, "rb") as f:
            data = f.read()
        assert (int(size), sha) == (n, hashlib.sha256(data).hexdigest()), name
        if name.endswith(".mpy"):
            assert data[:2] == b"M\x06"  # the .mpy header, version 6


@pytest.mark.cpython_only("BLE on the host is Bumble, a CPython library")
def test_ble_serving_passes_probation(tmp_path, runtime):
    # An update that boots into BLE (the boot mode, or WiFi's fallback)
    # serves once it advertises: that passes probation too.
    import shutil

    from esp32motor.ota import appslot

    state = state_dir(tmp_path, radio_mode="ble")
    lib = tree(tmp_path, "0.6.0")
    shutil.copytree(os.path.join(lib, "esp32motor"), os.path.join(state, "ota", "app1", "esp32motor"))
    appslot.save(state, {"app": "app1", "prev": "", "updated": "bundle",
                         "trial": {"kind": "bundle", "version": "0.6.0", "from": VERSION, "booted": False}})
    sim = start(state, "--radio", "ble", http=False, runtime=runtime)
    try:
        sim.wait_for("ota: version 0.6.0 passed probation")
        rec = appslot.load(state)
        assert "trial" not in rec and rec["app"] == "app1"
        assert sim.say("version").startswith("version: esp32motor 0.6.0")
    finally:
        sim.stop()
