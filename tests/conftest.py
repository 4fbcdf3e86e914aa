# pytest on CPython: the device package, the host tools and the shared pure
# tests are importable the same way the MicroPython VM runner sees them.
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in ("lib", "tools", "tests/pure"):
    sys.path.insert(0, os.path.join(ROOT, p))
