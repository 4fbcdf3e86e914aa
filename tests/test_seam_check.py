# The hardware seam, checked statically (tools/seam_check.py): the device
# package's calls into machine, network, bluetooth, esp32, time and select
# resolve against the published MicroPython esp32 stubs, and a wrong one in a
# copy of the package is reported with its line. The port's modules are
# imported only by the hardware layer, so no call escapes the check by going
# through an untyped handle elsewhere.
import ast
import os
import shutil
import subprocess
import sys

import pytest

from support.sim_proc import ROOT

TOOL = os.path.join(ROOT, "tools", "seam_check.py")


def _check(package, build):
    return subprocess.run([sys.executable, TOOL, "--package", str(package), "--build", str(build)],
                          capture_output=True, text=True, timeout=300)


def test_the_device_package_calls_the_port_api_as_published():
    r = _check(os.path.join(ROOT, "lib", "esp32motor"), os.path.join(ROOT, "build"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip().endswith("seam check: 0 wrong calls into machine, network, bluetooth, esp32, time, select "
                                     "(mypy, MicroPython esp32 stubs)"), r.stdout


@pytest.mark.parametrize("path, old, new, said", [
    ("hw/device.py", "duty_u16=0),", "duty_u17=0),", 'Unexpected keyword argument "duty_u17" for "PWM"'),
    ("hw/device.py", "machine.WDT(timeout=", "machine.WDT(timeout_ms=", 'Unexpected keyword argument "timeout_ms" for "WDT"'),
    ("hw/device.py", "network.WLAN(network.STA_IF)", "network.WLAN(network.STA_IFF)", 'no attribute "STA_IFF"'),
    ("hw/device.py", "machine.Pin(cfg.boot_pin, machine.Pin.IN", "machine.Pinn(cfg.boot_pin, machine.Pin.IN",
         'no attribute "Pinn"'),
    ("hw/device.py", "select.POLLIN)", "select.POLLINN)", 'no attribute "POLLINN"'),
    # esp32.Partition, the firmware updates' flash (Board.app_partitions ... confirm_firmware)
    ("hw/device.py", "Partition(label).writeblocks(block, buf)", "Partition(label).writeblocks(buf)",
     'No overload variant of "writeblocks" of "Partition"'),
    ("hw/device.py", "Partition(label).readblocks(block, buf)", "Partition(label).readblocks(block, buf, 0, 0)",
     'No overload variant of "readblocks" of "Partition"'),
    ("hw/device.py", "Partition(label).set_boot()", "Partition(label).set_boot(True)",
     'Too many arguments for "set_boot" of "Partition"'),
    ("hw/device.py", "run.get_next_update()", "run.next_update()", '"Partition" has no attribute "next_update"'),
    ("hw/device.py", "Partition(label).info()[3]", "Partition(label).size()", '"Partition" has no attribute "size"'),
    ("hw/device.py", "Partition.mark_app_valid_cancel_rollback()", "Partition.mark_app_valid()",
     '"type[Partition]" has no attribute "mark_app_valid"'),
    ("hw/device.py", "Partition(Partition.BOOT)", "Partition(Partition.BOOTED)", '"type[Partition]" has no attribute "BOOTED"'),
    # the excused stub mistake (Partition(Partition.RUNNING)) excuses nothing else
    ("hw/device.py", "Partition(label).info()[3]", "Partition(3).info()[3]",
     'Argument 1 to "Partition" has incompatible type "int"; expected "str"'),
    ("app.py", "ticks_diff(board.ticks_ms(), t0) < CRASH_WINDOW_MS", "ticks_diff(board.ticks_ms()) < CRASH_WINDOW_MS",
     '"ticks_diff"'),
])
def test_a_wrong_call_into_the_port_is_reported(tmp_path, path, old, new, said):
    pkg = tmp_path / "esp32motor"
    shutil.copytree(os.path.join(ROOT, "lib", "esp32motor"), pkg)
    src = (pkg / path).read_text()
    assert src.count(old) >= 1, old
    (pkg / path).write_text(src.replace(old, new, 1))
    r = _check(pkg, tmp_path / "build")
    assert r.returncode == 1, r.stdout + r.stderr
    (line,) = [ln for ln in r.stdout.splitlines() if ln.startswith("esp32motor/")]
    assert line.startswith("esp32motor/%s:" % path) and said in line, r.stdout


PORT = ("machine", "network", "bluetooth", "esp32")
# outside hw/: (file, module) and why
PORT_ELSEWHERE = {
    ("ota/__init__.py", "machine"): "the boot's last resort resets the board when the app, hw/ included, failed to load",
}


def test_only_the_hardware_layer_imports_the_port():
    pkg = os.path.join(ROOT, "lib", "esp32motor")
    found = set()
    for folder, _, files in os.walk(pkg):
        for name in files:
            if not name.endswith(".py"):
                continue
            path = os.path.join(folder, name)
            rel = os.path.relpath(path, pkg).replace(os.sep, "/")
            if rel.startswith("hw/"):
                continue
            with open(path) as f:
                tree = ast.parse(f.read())
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    mods = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level:
                    mods = [node.module]
                else:
                    continue
                found.update((rel, m.split(".")[0]) for m in mods if m.split(".")[0] in PORT)
    assert found == set(PORT_ELSEWHERE), found
