# pytest on CPython: the device package, the host tools and the shared pure
# tests are importable the same way the MicroPython VM runner sees them.
import os
import sys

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
