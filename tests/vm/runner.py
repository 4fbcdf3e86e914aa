# Test runner inside the MicroPython VM: runs unittest.TestCase classes of
# tests/pure, awaiting coroutine tests (the VM has no asyncio.run).
import asyncio
import sys
import unittest

sys.path[:0] = ["/proj/tests/pure", "/proj/lib", "/proj/tools", "/proj/extra"]
TEST_DATA = "/proj/tests/data"

ran = failed = skipped = 0
for modname in MODS.split(","):
    try:
        mod = __import__(modname)
    except Exception as e:
        print("ERROR importing", modname)
        sys.print_exception(e)
        failed += 1
        continue
    for cname in sorted(dir(mod)):
        cls = getattr(mod, cname)
        if not isinstance(cls, type) or not issubclass(cls, unittest.TestCase):
            continue
        if getattr(cls, "__module__", modname) != modname:
            continue  # imported base classes run where they are defined
        for tname in sorted(dir(cls)):
            if not tname.startswith("test"):
                continue
            t = cls()
            label = "%s.%s.%s" % (modname, cname, tname)
            try:
                if hasattr(t, "setUp"):
                    t.setUp()
                try:
                    r = getattr(t, tname)()
                    if r is not None and hasattr(r, "send"):
                        # in a task of its own, as code runs on a board: the
                        # VM's top-level coroutine cannot be woken by a cancel
                        # (asyncio.wait_for's timer, the server's timeouts)
                        await asyncio.create_task(r)
                finally:
                    if hasattr(t, "tearDown"):
                        t.tearDown()
                    t.doCleanups()
                ran += 1
            except unittest.SkipTest as e:
                skipped += 1
                print("skip", label, e)
            except Exception as e:
                ran += 1
                failed += 1
                print("FAIL", label)
                sys.print_exception(e)
print("VM RESULT ran=%d failed=%d skipped=%d" % (ran, failed, skipped))
