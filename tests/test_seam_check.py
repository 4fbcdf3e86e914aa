# The hardware seam, checked statically (tools/seam_check.py): the device
# package's calls into machine, network, bluetooth, esp32, time and select
# resolve against the published MicroPython esp32 stubs, and a wrong one in a
# copy of the package is reported with its line.
import os
import shutil
import subprocess
import sys

import pytest

from sim_proc import ROOT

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
    ("hw/device.py", "machine.Pin(0, machine.Pin.IN", "machine.Pinn(0, machine.Pin.IN", 'no attribute "Pinn"'),
    ("hw/device.py", "select.POLLIN)", "select.POLLINN)", 'no attribute "POLLINN"'),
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
