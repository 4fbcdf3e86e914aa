# The README's BLE recipe end to end: Bumble's `controllers` app links two
# virtual controllers on loopback TCP, the simulator serves the GATT table on
# one (--ble tcp-client:...), and outside clients use the other: Bumble's
# gatt-dump tool and a central that writes the Motors characteristic.
import asyncio
import os
import subprocess
import sys
import time

import pytest
from bumble.device import Device
from bumble.hci import Address
from bumble.transport import open_transport

from ble_central import Central  # tools/ble_central.py
from support.sim_proc import ROOT, end_process, free_port, sim_command, wait_port

pytestmark = pytest.mark.cpython_only("BLE on the host is Bumble, a CPython library")
BIN = os.path.dirname(sys.executable)


class Proc:
    def __init__(self, args, **kw):
        self.log = open(os.path.join(kw.pop("logdir"), "p%d.log" % id(self)), "w+")
        self.p = subprocess.Popen(args, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=self.log,
                                  stderr=subprocess.STDOUT, **kw)

    def text(self):
        if not self.log.closed:
            self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def wait_for(self, needle, timeout=30):
        end = time.time() + timeout
        while time.time() < end:
            if needle in self.text():
                return
            assert self.p.poll() is None, self.text()
            time.sleep(0.1)
        raise AssertionError("%r not seen in:\n%s" % (needle, self.text()))

    def stop(self):
        end_process(self.p)
        self.log.close()


def test_simulator_on_virtual_controllers(tmp_path, runtime):
    board_port, client_port = free_port(), free_port()
    ctl = Proc([sys.executable, "-m", "bumble.apps.controllers",
                "tcp-server:127.0.0.1:%d" % board_port, "tcp-server:127.0.0.1:%d" % client_port], logdir=tmp_path)
    sim = None
    try:
        wait_port(board_port)
        wait_port(client_port)
        sim = Proc(sim_command(runtime, "--radio", "ble", "--ble", "tcp-client:127.0.0.1:%d" % board_port,
                    "--state-dir", str(tmp_path / "state"), "--http-port", str(free_port())), logdir=tmp_path)
        sim.wait_for("radio: BLE mode")

        async def drive():
            t = await open_transport("tcp-client:127.0.0.1:%d" % client_port)
            try:
                dev = Device.with_hci("central", Address("C0:98:E5:49:00:02"), t.source, t.sink)
                central = await Central(device=dev).start()
                c = await (await central.connect()).discover()
                await c.write("motors", [30, 226, 0, 0])
                assert await c.read("motors") == bytes([30, 226, 0, 0])
                await c.disconnect()
            finally:
                await t.close()

        asyncio.run(asyncio.wait_for(drive(), 60))
        sim.wait_for("ble: write Motors handle 0x")
        sim.wait_for("motors stopped: ble disconnect")
        # The README's central, tools/ble_central.py, as a user runs it.
        # --timeout 30: the tool's 10 s to find the board ran out once on a loaded host
        tool = [sys.executable, os.path.join(ROOT, "tools", "ble_central.py"), "tcp-client:127.0.0.1:%d" % client_port,
                "--timeout", "30"]
        scan = subprocess.run(tool + ["scan"], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert scan.returncode == 0 and scan.stdout.startswith("found 'ESP32 Motor' at "), scan.stdout + scan.stderr
        r = subprocess.run(tool + ["motors", "10", "-10", "--hold", "0.5"], cwd=ROOT, capture_output=True, text=True,
                           timeout=60)
        assert r.stdout.splitlines()[:2] == ["wrote Motors: 0a f6 00 00", "motors: a=10 b=-10 c=0 d=0"], r.stderr
        sim.wait_for("ble: write Motors handle 0x0010 len 4: 0a f6 00 00")
        r = subprocess.run(tool + ["read", "st_list"], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.stdout.splitlines()[0] == "st list: 1 2 3", r.stdout + r.stderr
        # advertising restarted: the Bumble tool a user runs to dump the GATT table
        dump = subprocess.run([os.path.join(BIN, "bumble-gatt-dump"), "tcp-client:127.0.0.1:%d" % client_port,
                               "ESP32 Motor"], cwd=ROOT, capture_output=True, text=True, timeout=90)
        out = dump.stdout
        assert "uuid=E3910040-4567-4321-ABCD-ABCDEF012345" in out, out + dump.stderr
        for uuid, props in (("E3910003", "READ|WRITE|NOTIFY"), ("E3910004", "WRITE"), ("E3910006", "READ"),
                            ("E3910011", "READ|NOTIFY"), ("E3910012", "WRITE"), ("E3910013", "READ")):
            assert "uuid=%s-4567-4321-ABCD-ABCDEF012345, %s)" % (uuid, props) in out, out
    finally:
        if sim:
            sim.stop()
        ctl.stop()
    assert "simulator stopped, motors off" in sim.text()
    # stopped with gatt-dump's connection still open: no Bumble traceback
    assert "Traceback" not in sim.text() and "InvalidStateError" not in sim.text()


def test_unreachable_transport_leaves_the_rest_running(tmp_path, runtime):
    port = free_port()  # nothing listens there
    http = free_port()
    sim = Proc(sim_command(runtime, "--radio", "ble", "--ble", "tcp-client:127.0.0.1:%d" % port,
                           "--state-dir", str(tmp_path / "state"), "--http-port", str(http), "--no-console"),
               logdir=tmp_path)
    try:
        sim.wait_for("ble: cannot open Bumble transport tcp-client:127.0.0.1:%d" % port)
        time.sleep(0.5)
        assert sim.p.poll() is None  # still running: console and motors keep working
    finally:
        sim.stop()


def test_ble_central_tool_has_help_and_says_what_is_wrong():
    tool = [sys.executable, os.path.join(ROOT, "tools", "ble_central.py")]
    h = subprocess.run(tool + ["--help"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert h.returncode == 0 and "motors A B [C D]" in h.stdout and "tcp-client:127.0.0.1:9001" in h.stdout
    port = free_port()  # nothing listens there
    r = subprocess.run(tool + ["tcp-client:127.0.0.1:%d" % port, "scan"], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode != 0 and r.stderr.strip().startswith("ble_central: cannot open tcp-client:127.0.0.1:%d" % port)
    assert "Traceback" not in r.stderr
