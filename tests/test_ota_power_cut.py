# Power cuts during an update: the simulator is killed with SIGKILL at
# random points of an upload (after a random number of bytes) and of the
# switch and reboot after it (a random delay once all is sent or once it is
# answered), 24 times in a row on one state dir. Every restart must boot and serve, on the old
# version or the new one, and the app it runs must be whole.
import hashlib
import importlib.util
import os
import random
import socket
import time

from esp32motor import VERSION
from support.ota_sim import KEY, state_dir, tree
from support.sim_proc import ROOT, Sim

CUTS = 24


def _tool():
    spec = importlib.util.spec_from_file_location("ota_tool", os.path.join(ROOT, "tools", "ota.py"))
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


def upload_bytes(lib, mpy=None):
    head, parts, version = _tool().make_bundle(KEY, lib, mpy, "four_motor")
    body = head
    for path, _ in parts:
        with open(path, "rb") as f:
            body += f.read()
    return body, version


def slot_is_whole(state, slot):
    # Every file the slot's signed manifest lists is there with its hash.
    d = os.path.join(state, "ota", slot)
    with open(os.path.join(d, "MANIFEST")) as f:
        for line in f:
            w = line.split()
            if w[0] == "file":
                with open(os.path.join(d, w[3]), "rb") as g:
                    assert hashlib.sha256(g.read()).hexdigest() == w[2], (slot, w[3])


def test_sigkill_at_random_points_leaves_a_bootable_board(tmp_path, runtime):
    rnd = random.Random(17)
    state = state_dir(tmp_path)
    seen = set()
    sim = Sim(state, "--no-console", runtime=runtime)
    try:
        # the bundle this board takes: sources on CPython, .mpy files under the unix port
        body, new = upload_bytes(tree(tmp_path, "0.2.0"), sim.get("/ota")[1]["mpy"])
        request = b"POST /ota/bundle HTTP/1.1\r\nContent-Length: %d\r\n\r\n" % len(body)
        for i in range(CUTS):
            during = i % 3 != 2  # two of three cuts in the upload, one in the switch or reboot
            cut = rnd.randrange(len(body)) if during else len(body)
            # Of the cuts after the last byte, half fall at a random time after
            # it (checking, the switch or the reboot) and half at a random time
            # after the answer (the reboot into the new version): a slow host
            # takes longer than the first delay to check a bundle, and the
            # second half still cuts on the new version's side.
            answered = not during and i % 6 == 5
            s = socket.create_connection(("127.0.0.1", sim.port), 5)
            try:
                s.sendall(request + body[:cut])
                if answered:
                    s.settimeout(60)
                    s.recv(1)
                if during:
                    time.sleep(rnd.uniform(0, 0.05))
                else:
                    time.sleep(rnd.uniform(0, 0.6))
            except OSError:
                pass
            sim.kill()
            s.close()
            # Power back: it boots and serves, on one of the two versions.
            sim = Sim(state, "--no-console", runtime=runtime)
            code, st = sim.get("/ota")
            assert code == 200, st
            assert st["version"] in (VERSION, new), st
            seen.add(st["version"])
            if st["app"] != "deployed":
                slot_is_whole(state, st["app"])
            assert "Traceback" not in sim.log(), sim.log()
    finally:
        sim.stop()
    assert seen == {VERSION, new}  # the cuts hit both sides of the switch
