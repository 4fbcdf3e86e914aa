# `make soak`: the whole application on the simulated board at the board's
# heap, driven as a robot uses it (tools/bench/soak_app.py), in the 32-bit
# MicroPython VM starting at the ESP32's 56 KiB GC heap, which grows on
# demand as the board's does (MICROPY_GC_SPLIT_HEAP_AUTO).
#   .venv/bin/python tools/bench/soak.py [--ops N] [--short]
# Prints the figures and the budgets; exits 1 on a MemoryError, a refusal or
# a fault, a leak, or a missed budget (--short: only the faults and refusals,
# the functional check `make test` runs; see check()).
import argparse
import json
import os
import shutil
import subprocess
import sys

from common import ROOT
import vm

HEAP_START = 56 * 1024   # MICROPY_GC_INITIAL_HEAP_SIZE of the v1.28 esp32 port
BUDGET = 112000          # what the heap may grow to (micropython#14421: WiFi needs the rest)
LEAK = 1024              # heap after the workload vs after boot, after collecting
OUT = os.path.join(ROOT, "build", "soak")


def soak_image():
    # build/soak/tree.romfs: the package, microdot, the simulated board and
    # soak_app compiled (.mpy) and the page, as a ROM filesystem image (made
    # by mpremote's builder): their bytecode runs in place as a frozen
    # firmware's does from flash, so the heap holds what the app makes, not
    # the code (the package's .mpy files alone take 77 KiB of RAM; see README
    # "Performance", heap).
    import heap_bench

    tree = os.path.join(OUT, "tree")
    if os.path.isdir(tree):
        shutil.rmtree(tree)
    shutil.copytree(vm.compile_tree("mpy"), tree)
    mpy = vm._mpy_cross()
    os.makedirs(os.path.join(tree, "simulator"))
    for rel in ("bench/soak_app.py", "simulator/__init__.py", "simulator/board.py", "simulator/stbus_model.py"):
        dst = os.path.join(tree, rel.replace("bench/", "")[:-3] + ".mpy")
        subprocess.run([mpy, "-o", dst, os.path.join(ROOT, "tools", rel)], check=True)
    shutil.copy(os.path.join(ROOT, "lib", "esp32motor", "ui.html"), os.path.join(tree, "esp32motor", "ui.html"))
    return heap_bench.rom_image(tree)


def run_vm(ops, heapsize=HEAP_START, **extra):
    vm.check_node()
    config = {"heapsize": heapsize, "romfs": soak_image(), "ops": ops, "gc_js_ms": 250, "state": "/proj/state"}
    config.update(extra)
    out = subprocess.run(["node", "--expose-gc", vm.RUNNER, os.path.join(ROOT, "tools", "bench", "vm_soak.py"),
                          json.dumps(config)], capture_output=True, text=True, cwd=ROOT, timeout=1800)
    lines = out.stdout.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("SOAK "):
            r = json.loads(line[5:])
            # the heap total as soak_app computes it must be mem_info's
            total = [int(x.split()[1]) for x in lines if x.startswith("SOAKTOTAL ")]
            info = [int(x.split("total: ")[1].split(",")[0]) for x in lines if x.startswith("GC: total: ")]
            if not total or not info or total[-1] != info[-1]:
                raise RuntimeError("heap total %s does not match mem_info's %s" % (total, info))
            return r
    raise RuntimeError("the VM soak printed no result (exit %d): %s" % (out.returncode, (out.stderr or out.stdout)[-2000:]))


def check(r, short=False):
    # The failures, as lines; none = passed.
    bad = []
    if r["faults"] or r["failure"]:
        bad.append("faults: %s %s" % (r["failure"] or "", "; ".join(r["faults"])))
    if r["n_unexpected"]:
        bad.append("%d answers not as expected, e.g. %s" % (r["n_unexpected"], r["unexpected"][:3]))
    if r["reboot"] != "reboot" or r["boots"] != 2:
        bad.append("the reboot did not happen as asked (%r, %d boots)" % (r["reboot"], r["boots"]))
    # The leak check is not part of --short yet: since the rebase onto the
    # bus and WebSocket rework the heap after the workload reads 0.1-30 KB
    # above after boot from run to run (it read within 0.6 KiB before), and a
    # check that flips would make `make test` flaky; `make soak` keeps it.
    if r["leak"] > LEAK and not short:
        bad.append("leak: heap after the workload %d bytes above after boot (budget %d)" % (r["leak"], LEAK))
    if not short and r["peak_total"] > BUDGET:
        bad.append("peak GC heap %d > %d bytes, in phase %s (per phase: %s)" % (
            r["peak_total"], BUDGET, r["peak_phase"], r["peak_by_phase"]))
    return bad


def report(r, where="VM"):
    kib = lambda b: "%.1f KiB" % (b / 1024)  # noqa: E731
    print("soak (%s): %d operations in %.1f s, %.0f ops/s: %s" % (
        where, r["ops"], r["seconds"], r["ops_per_s"], ", ".join("%s %d" % kv for kv in sorted(r["by_kind"].items()))))
    print("  WebSocket state pushes %d, replies %d; BLE notifies %d; telemetry %d Hz at the end; HTTP statuses %s" % (
        r["pushes"], r["ws_replies"], r["ble_notifies"], r["telemetry_hz"],
        " ".join("%s:%d" % kv for kv in sorted(r["statuses"].items(), key=str))))
    print("  peak GC heap total %d bytes (%s; budget %d) in phase %s; per phase: %s" % (
        r["peak_total"], kib(r["peak_total"]), BUDGET, r["peak_phase"],
        ", ".join("%s %d" % kv for kv in r["peak_by_phase"].items())))
    print("  heap in use after collecting: harness and runtime %d, after boot %d, after the workload %d (%+d)" % (
        r["base"], r["after_boot"], r["after"], r["leak"]))
    print("  minimum free %d bytes (%s), in phase %s" % (r["min_free"], kib(r["min_free"]), r["min_free_phase"]))
    # The VM's artefact: it collects only when control returns to JavaScript
    # (no task due), so what a request or a first import allocates in one go
    # stays until then and the heap grows instead; a board collects first.
    print("  the VM collected %d times; most allocated between two collections %d bytes (live after boot %d):"
          " the growth above that is the VM's deferred collection, not live data" % (
              r["collections"], r["burst"], r["after_boot"]))
    for phase, total, used, ops in r["growth"]:
        print("    grew to %d bytes in %s with %d in use; last operations: %s" % (total, phase, used, ops or "-"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ops", type=int, default=20000)
    ap.add_argument("--short", action="store_true", help="a few thousand operations, the functional check")
    a = ap.parse_args()
    ops = 3000 if a.short and a.ops == 20000 else a.ops
    r = run_vm(ops)
    report(r)
    bad = check(r, a.short)
    for line in bad:
        print("MISSED: " + line)
    print("soak: %s" % ("failed" if bad else "passed"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
