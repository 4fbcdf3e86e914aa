# pytest on CPython: the device package, the host tools and the shared pure
# tests are importable the same way the MicroPython VM runner sees them.
import fcntl
import os
import re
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
    from bridge_procs import Procs

    procs = Procs(tmp_path)
    yield procs.virtual_bus
    procs.close()


# --- the simulator's two runtimes ------------------------------------------
# Every test that drives tools/sim.py as a process takes `runtime` and runs
# once per runtime with the same assertions. A test that cannot run under
# the MicroPython unix port says why with @pytest.mark.cpython_only(reason);
# the summary counts those skips.
from support.sim_proc import RUNTIMES  # noqa: E402

_MPY_SKIP = "not on the MicroPython unix port: "


def pytest_configure(config):
    config.addinivalue_line("markers", "cpython_only(reason): the test cannot run on the MicroPython unix port")
    config.addinivalue_line("markers", "serial(reason): the test runs while no other test runs (parallel runs)")


@pytest.fixture(scope="module", params=RUNTIMES)
def runtime(request):
    return request.param


# tryfirst: the groups are marked before pytest-xdist reads them.
@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        mark = item.get_closest_marker("cpython_only")
        spec = getattr(item, "callspec", None)
        if mark and spec and spec.params.get("runtime") == "micropython":
            item.add_marker(pytest.mark.skip(reason=_MPY_SKIP + mark.args[0]))
        group = _shared_sim_group(item)
        if group:
            item.add_marker(pytest.mark.xdist_group(group))


def pytest_terminal_summary(terminalreporter):
    skipped = [r for r in terminalreporter.stats.get("skipped", [])
               if isinstance(r.longrepr, tuple) and _MPY_SKIP in str(r.longrepr[2])]
    ran = [r for key in ("passed", "failed") for r in terminalreporter.stats.get(key, [])
           if r.when == "call" and re.search(r"[\[-]micropython[\]-]", r.nodeid)]
    terminalreporter.write_line("MicroPython unix port: %d end-to-end tests ran, %d skipped (cannot run there)"
                                % (len(ran), len(skipped)))
    for r in sorted(skipped, key=lambda r: r.nodeid):  # parallel workers report in any order
        terminalreporter.write_line("  skipped on MicroPython: %s (%s)" % (r.nodeid, r.longrepr[2]))


# --- parallel runs ---------------------------------------------------------
# `make test` runs pytest-xdist workers (-n, pytest.ini's --dist loadgroup):
# most end-to-end tests wait on real timeouts, deadlines and restarts, so
# several run at once. Three rules keep them correct together:
# - the tests of a module that share one simulator (a module-scoped `sim`
#   fixture) run on one worker per runtime, so it starts once per runtime;
# - tests that share files under build/ name one xdist_group (deploy);
# - a test marked serial(reason) measures timing that other tests' load
#   would distort: it starts when the running tests end, and none starts
#   until it ends (a readers-writer lock over the run's shared temp folder).
def _shared_sim_group(item):
    defs = getattr(item, "_fixtureinfo", None)
    sim = defs.name2fixturedefs.get("sim") if defs else None
    if not sim or sim[-1].scope != "module":
        return None
    spec = getattr(item, "callspec", None)
    return "%s-%s" % (item.module.__name__, spec.params.get("runtime", "") if spec else "")


@pytest.fixture(autouse=True)
def _serial_or_together(request, tmp_path_factory):
    if not hasattr(request.config, "workerinput"):  # not a worker: one test at a time anyway
        yield
        return
    run = tmp_path_factory.getbasetemp().parent  # shared by this run's workers
    with open(run / "serial-gate.lock", "a") as gate, open(run / "serial-run.lock", "a") as running:
        if request.node.get_closest_marker("serial"):
            fcntl.flock(gate, fcntl.LOCK_EX)      # no test starts from now ...
            fcntl.flock(running, fcntl.LOCK_EX)   # ... and the running ones have ended
        else:
            fcntl.flock(gate, fcntl.LOCK_SH)
            fcntl.flock(running, fcntl.LOCK_SH)
            fcntl.flock(gate, fcntl.LOCK_UN)
        yield  # the locks go with the files


@pytest.fixture
def patient_sdk(monkeypatch):
    # The Feetech SDK waits 50 ms beyond a reply's wire time (LATENCY_TIMER,
    # meant for a USB adapter's latency), then takes a late reply for the next
    # request's. A loaded CI host running the virtual bus in Python (and the
    # bridge, and socat) can be slower than that, even than 200 ms, so the SDK
    # tests allow 500 ms, as a user on a busy WiFi would raise it (README).
    import scservo_sdk as scs

    monkeypatch.setattr(scs.port_handler, "LATENCY_TIMER", 500)
