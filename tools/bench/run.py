#!/usr/bin/env python3
# `make bench`: every benchmark, then one table (each figure against its
# baseline from the same run) and the machine it ran on. Benchmarks report;
# they never fail the build: a missed target reads MISSED in the table and
# a benchmark that cannot run (no node, no gcc) prints why and is left out.
import argparse
import importlib
import os
import sys
import time
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import machine, table  # noqa: E402

BENCHES = ("http", "codec", "bus", "bridge", "telemetry", "heap", "startup", "mqtt")


def main(argv=None):
    p = argparse.ArgumentParser(description="Benchmarks: each figure against a baseline from the same run.")
    p.add_argument("--only", action="append", choices=BENCHES, help="run only these (repeatable)")
    p.add_argument("--quick", action="store_true", help="tiny configuration (the smoke test's)")
    p.add_argument("--c-bench", default=None, help="the built C codec benchmark (make c-bench's program)")
    args = p.parse_args(argv)
    rows = []
    problems = []
    notes = []
    for name in args.only or BENCHES:
        t0 = time.perf_counter()
        print("bench: %s ..." % name, file=sys.stderr, flush=True)
        mod = importlib.import_module(name + "_bench")
        kw = {"quick": args.quick}
        if name == "codec":
            kw["c_bench"] = args.c_bench
        try:
            rows.extend(mod.run(**kw))
            notes.extend(getattr(mod, "notes", ()))
        except Exception as e:  # report, keep going: benchmarks never fail the build
            traceback.print_exc()
            problems.append("%s: not measured (%s)" % (name, e))
        print("bench: %s done in %.1f s" % (name, time.perf_counter() - t0), file=sys.stderr, flush=True)
    print(table(rows))
    print()
    for line in machine():
        print(line)
    for line in notes + problems:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
