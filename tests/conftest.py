# pytest on CPython: the device package, the host tools and the shared pure
# tests are importable the same way the MicroPython VM runner sees them.
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in ("lib", "tools", "tests/pure"):
    sys.path.insert(0, os.path.join(ROOT, p))

# Property tests: a quick profile for `make test`, a long one for `make fuzz`
# (HYPOTHESIS_PROFILE=fuzz: 10 000 examples per surface).
from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile("fast", max_examples=60, deadline=None, derandomize=True)
settings.register_profile("fuzz", max_examples=10000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fast"))


@pytest.fixture
def stbus(tmp_path):
    # start(*args) -> the link of a tools/stbus_sim.py virtual bus on a pty
    # (`--ids 1,2 --fault-rate 0.1` ...); every bus ends with the test.
    procs = []

    def start(*args):
        link = str(tmp_path / ("stbus%d" % len(procs)))
        p = subprocess.Popen([sys.executable, os.path.join(ROOT, "tools", "stbus_sim.py"), "--link", link]
                             + list(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(p)
        pty = p.stdout.readline().strip()
        assert pty.startswith("/dev/"), p.stderr.read()
        assert os.path.realpath(link) == os.path.realpath(pty)
        return link

    yield start
    for p in procs:
        p.terminate()
        p.wait(5)
        p.stdout.close()
        p.stderr.close()
