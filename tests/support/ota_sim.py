# Helpers for the update tests on the simulator: a copy of the package with
# another version (and, for the failure cases, a broken part), a state dir
# with the signing key set, and tools/ota.py run against the simulator.
import json
import os
import shutil
import subprocess
import sys
import time

from support.sim_proc import ROOT, Sim

KEY = "test-ota-key"


def tree(where, version, patch=None):
    # -> a lib folder holding the package at `version`; patch(pkg_dir) may break it.
    lib = os.path.join(str(where), "lib-" + version)
    pkg = os.path.join(lib, "esp32motor")
    shutil.copytree(os.path.join(ROOT, "lib", "esp32motor"), pkg,
                    ignore=shutil.ignore_patterns("__pycache__"))
    init = os.path.join(pkg, "__init__.py")
    with open(init) as f:
        text = f.read()
    with open(init, "w") as f:
        f.write(text.replace('VERSION = "', 'VERSION = "%s"  # was "' % version, 1))
    if patch:
        patch(pkg)
    return lib


def edit(path, old, new):
    with open(path) as f:
        text = f.read()
    assert old in text, (path, old)
    with open(path, "w") as f:
        f.write(text.replace(old, new, 1))


def state_dir(where, **settings):
    d = os.path.join(str(where), "state")
    os.makedirs(d, exist_ok=True)
    values = {"ota_key": KEY}
    values.update(settings)
    with open(os.path.join(d, "settings.json"), "w") as f:
        json.dump(values, f)
    return d


def ota_tool(port, *args, timeout=120):
    # tools/ota.py as a user runs it: -> (exit code, stdout, stderr)
    p = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "ota.py"), "--host", "127.0.0.1:%d" % port,
                        *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    return p.returncode, p.stdout, p.stderr


def boots(sim):
    return sim.log().count("HTTP on http://127.0.0.1:%d/" % sim.port)


def wait_boots(sim, n, timeout=30):
    end = time.time() + timeout
    while time.time() < end:
        if boots(sim) >= n:
            return
        time.sleep(0.05)
    raise AssertionError("fewer than %d boots:\n%s" % (n, sim.log()))


def start(state, *args, http=True, runtime="cpython"):
    return Sim(state, *args, http=http, runtime=runtime)
