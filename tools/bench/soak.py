# `make soak`: the whole application on the simulated board at the board's
# heap, driven as a robot uses it (tools/bench/soak_app.py), in two runs:
#   - the 32-bit MicroPython VM starting at the ESP32's 56 KiB GC heap, which
#     grows on demand as the board's does (MICROPY_GC_SPLIT_HEAP_AUTO);
#   - the MicroPython unix port under a hard cap (-X heapsize): 112 000 bytes
#     times this app's 64-bit/32-bit heap ratio, measured first in the same
#     run by the heap bench's two app figures (VM and unix port, same image).
#   .venv/bin/python tools/bench/soak.py [--ops N] [--short] [--only vm|unix]
# Prints the figures and the budgets; exits 1 on a MemoryError, a refusal or
# a fault, an answer not as expected, a leak, or a missed budget (--short:
# the functional check `make test` runs: all of those but the heap's
# figures, which a shorter workload does not reach; see check()).
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

from common import ROOT
import vm

HEAP_START = 56 * 1024   # MICROPY_GC_INITIAL_HEAP_SIZE of the v1.28 esp32 port
BUDGET = 112000          # what the heap may grow to (micropython#14421: WiFi needs the rest)
LEAK = 1024              # heap after the workload vs after boot, after collecting
MIN_FREE = 16 * 1024     # under the unix port's cap, scaled to 32-bit
MIN_BLOCK = 4 * 1024     # the largest free block there, scaled to 32-bit
OUT = os.path.join(ROOT, "build", "soak")
HERE = os.path.dirname(os.path.abspath(__file__))
_BLOCK_64 = 32           # bytes per GC block on a 64-bit port (mem_info counts blocks)


def soak_image():
    # build/soak/tree.romfs: the package, microdot, the simulated board and
    # soak_app compiled (.mpy) and the page, as a ROM filesystem image (made
    # by mpremote's builder): their bytecode runs in place as a frozen
    # firmware's does from flash, so the heap holds what the app makes, not
    # the code (the package's .mpy files alone take 77 KiB of RAM; see
    # docs/performance.md, heap).
    import heap_bench

    tree = os.path.join(OUT, "tree")
    if os.path.isdir(tree):
        shutil.rmtree(tree)
    shutil.copytree(vm.compile_tree("mpy"), tree)
    mpy = vm._mpy_cross()
    os.makedirs(os.path.join(tree, "simulator"))
    for rel in ("bench/soak_app.py", "simulator/__init__.py", "simulator/board.py", "simulator/stbus_model.py",
                "simulator/sha1.py"):
        dst = os.path.join(tree, rel.replace("bench/", "")[:-3] + ".mpy")
        subprocess.run([mpy, "-o", dst, os.path.join(ROOT, "tools", rel)], check=True)
    shutil.copy(os.path.join(ROOT, "lib", "esp32motor", "http", "ui.html"), os.path.join(tree, "esp32motor", "http", "ui.html"))
    return heap_bench.rom_image(tree)


def _result(lines, where, rc, err):
    for line in lines:
        if line.startswith("SOAK "):
            return json.loads(line[5:])
    raise RuntimeError("the %s soak printed no result (exit %d): %s" % (where, rc, err[-2000:]))


def run_vm(ops, image=None, heapsize=HEAP_START, **extra):
    vm.check_node()
    config = {"heapsize": heapsize, "romfs": image or soak_image(), "ops": ops, "gc_js_ms": 250,
              "state": "/proj/state"}
    config.update(extra)
    out = subprocess.run(["node", "--expose-gc", vm.RUNNER, os.path.join(HERE, "vm_soak.py"), json.dumps(config)],
                         capture_output=True, text=True, cwd=ROOT, timeout=1800)
    lines = out.stdout.splitlines()
    r = _result(lines, "VM", out.returncode, out.stderr or out.stdout)
    # the heap total as soak_app computes it must be mem_info's
    total = [int(x.split()[1]) for x in lines if x.startswith("SOAKTOTAL ")]
    info = [int(x.split("total: ")[1].split(",")[0]) for x in lines if x.startswith("GC: total: ")]
    if not total or not info or total[-1] != info[-1]:
        raise RuntimeError("heap total %s does not match mem_info's %s" % (total, info))
    return r


def heap_ratio(image):
    # This app's 64-bit/32-bit heap ratio: the heap bench's whole app after
    # boot (tools/bench/vm_heap.py and unix_heap.py: the simulated board, two
    # requests) from the soak's ROM image on both, so both figures are the
    # app's objects, without bytecode; the VM's asyncio with the soak's timer
    # (soak_app._Timers), so no proxy of the VM's own is in its figure.
    import heap_bench

    lib = vm.compile_tree("mpy")
    v = vm.run("vm_heap.py", {"mode": "app", "run_ms": 1500, "rom": True, "timers": True}, [image])[0]
    u = heap_bench.unix_app(lib, rom=image)
    if v.get("failure") or not v.get("app"):
        raise RuntimeError("the app failed in the VM: %s" % v.get("failure"))
    return u["app"] / float(v["app"]), v["app"], u["app"]


def _unix(config, image, heapsize=None):
    sys.path.insert(0, os.path.join(ROOT, "tools"))
    from simulator.unix import micropython_command, micropython_path

    with tempfile.TemporaryDirectory(prefix="soak-unix-") as state:
        config = dict(config, state=state)
        cfg = os.path.join(state, "soak.json")
        with open(cfg, "w") as f:
            json.dump(config, f)
        cmd = micropython_command() + (["-X", "heapsize=%d" % heapsize] if heapsize else [])
        env = dict(os.environ, MICROPYPATH=micropython_path())
        out = subprocess.run(cmd + [os.path.join(HERE, "unix_soak.py"), cfg, image],
                             capture_output=True, text=True, cwd=ROOT, env=env, timeout=1800)
    return out


def run_unix(ops, ratio, image, **extra):
    # First the harness's own share on this runtime (the runtime, the soak's
    # clients and the simulated board with its virtual servos, before the
    # app): the cap is the board's budget for the app scaled to 64-bit, plus
    # the image (a board keeps it in flash) and that share (a board has none
    # of it), so the app has exactly 112 000 bytes times the ratio.
    probe = _unix({"ops": 0, "probe": True}, image)
    p = _result(probe.stdout.splitlines(), "unix-port probe", probe.returncode, probe.stderr or probe.stdout)
    image_bytes = os.path.getsize(image)
    harness = p["base"] - p["runtime"]
    cap = int(BUDGET * ratio) + image_bytes + harness
    config = {"ops": ops, "collect_ms": 100, "ratio": ratio}
    config.update(extra)
    out = _unix(config, image, heapsize=cap)
    lines = out.stdout.splitlines()
    r = _result(lines, "unix-port", out.returncode, out.stderr or out.stdout)
    # mem_info() after each of the sampler's collections: the largest free
    # block ("max free sz", in blocks) at its least, with the phase it was in
    phase, worst, worst_phase, per_phase, last, worst_at = "boot", None, None, [], "", ""
    for line in lines:
        if line.startswith("SOAKPHASE "):
            phase = line[10:]
        elif line.startswith("SOAKLAST "):
            last = line[9:]
        elif "max free sz: " in line and phase != "boot":
            b = int(line.split("max free sz: ")[1]) * _BLOCK_64
            if worst is None or b < worst:
                worst, worst_phase, worst_at = b, phase, last
            if not per_phase or per_phase[-1][0] != phase:
                per_phase.append([phase, b])
            per_phase[-1][1] = min(per_phase[-1][1], b)
    r.update(cap=cap, ratio=ratio, image_bytes=image_bytes, harness=harness, runtime_64=p["runtime"],
             max_free_block=worst, max_free_block_phase=worst_phase, max_free_block_phases=per_phase,
             max_free_block_at=worst_at,
             exit=out.returncode,
             memory_errors=(out.stdout + out.stderr).count("MemoryError"))
    return r


def board_estimate(r):
    # What the board's heap would have grown to, from the VM's figures: the
    # live heap at its highest (in use just after a collection) less the
    # harness's and the simulated board's share (in the heap before the app
    # starts, above the runtime's own), against the heap's sizes as it
    # doubles from its first area.
    need = r["live_peak"] - (r["base"] - r["runtime"])
    total = r["first_area"]
    while total < need:
        total *= 2
    return need, total


def check(r, where, short=False):
    # The failures, as lines; none = passed.
    bad = []
    if r["faults"] or r["failure"]:
        bad.append("faults: %s %s" % (r["failure"] or "", "; ".join(r["faults"])))
    if r.get("memory_errors"):
        bad.append("%d MemoryError lines in the output" % r["memory_errors"])
    if r["n_unexpected"]:
        bad.append("%d answers not as expected, e.g. %s" % (r["n_unexpected"], r["unexpected"][:3]))
    if r["reboot"] != "reboot" or r["boots"] != 2:
        bad.append("the reboot did not happen as asked (%r, %d boots)" % (r["reboot"], r["boots"]))
    if r["leak"] > LEAK:
        bad.append("leak: the live heap grew by at least %d bytes over each half of the workload (budget %d): first half %+d,"
                   " second half %+d" % (r["leak"], LEAK, r["before_reboot"] - r["after_boot"],
                                         r["after"] - r["after_reboot"]))
    if short:
        return bad
    if where == "VM":
        need, total = board_estimate(r)
        if total > BUDGET:
            bad.append("the board's heap would grow to %d > %d bytes (live peak %d in phase %s)" % (
                total, BUDGET, need, r["live_peak_phase"]))
    else:
        if r["min_free"] / r["ratio"] < MIN_FREE:
            bad.append("least free under the cap %d bytes (32-bit: %d) < %d, in phase %s" % (
                r["min_free"], r["min_free"] / r["ratio"], MIN_FREE, r["min_free_phase"]))
        if r["max_free_block"] is None or r["max_free_block"] / r["ratio"] < MIN_BLOCK:
            bad.append("largest free block %s bytes (32-bit: %s) < %d, in phase %s" % (
                r["max_free_block"], r["max_free_block"] and int(r["max_free_block"] / r["ratio"]), MIN_BLOCK,
                r["max_free_block_phase"]))
    return bad


def _kib(b):
    return "%.1f KiB" % (b / 1024.0)


def report_common(r, where):
    print("soak (%s): %d operations in %.1f s, %.0f ops/s: %s" % (
        where, r["ops"], r["seconds"], r["ops_per_s"], ", ".join("%s %d" % kv for kv in sorted(r["by_kind"].items()))))
    print("  WebSocket state pushes %d, replies %d; BLE notifies %d; telemetry %d Hz at the end; HTTP statuses %s" % (
        r["pushes"], r["ws_replies"], r["ble_notifies"], r["telemetry_hz"],
        " ".join("%s:%d" % kv for kv in sorted(r["statuses"].items(), key=str))))
    print("  heap in use after collecting: runtime %d, + harness and simulated board %d; after the warm-up %d,"
          " after the first half %d (%+d); after the reboot and a warm-up %d, after the second half %d (%+d)" % (
              r["runtime"], r["base"] - r["runtime"], r["after_boot"], r["before_reboot"],
              r["before_reboot"] - r["after_boot"], r["after_reboot"], r["after"], r["after"] - r["after_reboot"]))
    if r.get("first_app_freed") is False:
        print("  the app before the reboot was still in the heap at the end (%+d bytes from the warm-up to the end):"
              " the in-process reboot is the harness's, a board's is a reset" % (r["after"] - r["after_boot"]))


def report_vm(r):
    report_common(r, "VM, 32-bit, heap from 56 KiB, grows on demand")
    need, total = board_estimate(r)
    print("  live heap at its highest %d bytes (in phase %s; running: %s), of which harness and simulated board %d:"
          " the app's %d (%s) fit in %d bytes, the board's heap after %s (budget %d)" % (
              r["live_peak"], r["live_peak_phase"], r["live_peak_at"], r["base"] - r["runtime"], need, _kib(need),
              total, "its first growth" if total == 2 * r["first_area"] else "%d areas" % (total // r["first_area"]),
              BUDGET))
    print("  the VM's own heap grew to %d bytes (%s), in phase %s; per phase: %s" % (
        r["peak_total"], _kib(r["peak_total"]), r["peak_phase"], ", ".join("%s %d" % kv for kv in r["peak_by_phase"].items())))
    # The VM's artefacts, each with its share.
    print("  why the VM's total is not the board's: (1) the harness and the simulated board hold %d bytes a board"
          " has not; (2) it collects only when control returns to JavaScript (%d collections here, the clients"
          " hand control back after every operation): up to %d bytes were allocated between two collections"
          " (in %s), garbage a board collects as soon as an allocation needs the room; (3) its asyncio handed JavaScript"
          " a proxy pair per wakeup (%s wakeups here), held until both collectors ran; the soak gives asyncio"
          " one JavaScript timer instead, so none is made" % (
              r["base"] - r["runtime"], r["collections"], r["burst"], r.get("burst_at") or "-", r.get("wakeups")))
    for phase, t, used, ops in r["growth"]:
        print("    the VM grew to %d bytes in %s with %d in use; last operations: %s" % (t, phase, used, ops or "-"))


def report_unix(r):
    report_common(r, "unix port, 64-bit, hard cap")
    q = r["ratio"]
    print("  cap %d bytes = 112 000 x %.3f (this app's 64-bit/32-bit heap ratio, measured above) + the ROM image"
          " %d (a board keeps it in flash) + harness and simulated board %d (measured first: a board has none)" % (
              r["cap"], q, r["image_bytes"], r["harness"]))
    print("  least free after a collection %d bytes = %d at 32-bit (%s; target >= %d), in phase %s" % (
        r["min_free"], r["min_free"] / q, _kib(r["min_free"] / q), MIN_FREE, r["min_free_phase"]))
    print("  largest free block at its least %s bytes = %s at 32-bit (target >= %d), in phase %s" % (
        r["max_free_block"], r["max_free_block"] and int(r["max_free_block"] / q), MIN_BLOCK, r["max_free_block_phase"]))
    print("    the operations running then: %s" % (r["max_free_block_at"] or "-"))
    print("    per phase, at 32-bit: " + ", ".join("%s %d" % (p, b / q) for p, b in r["max_free_block_phases"]))
    print("  live heap at its highest %d bytes, in phase %s (running: %s)" % (
        r["live_peak"], r["live_peak_phase"], r["live_peak_at"]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ops", type=int, default=20000)
    ap.add_argument("--short", action="store_true", help="a few thousand operations, the functional check")
    ap.add_argument("--only", choices=("vm", "unix"))
    a = ap.parse_args()
    ops = 3000 if a.short and a.ops == 20000 else a.ops
    image = soak_image()
    bad = []
    if a.only != "unix":
        r = run_vm(ops, image)
        report_vm(r)
        bad += ["VM: " + x for x in check(r, "VM", a.short)]
    if a.only != "vm":
        ratio, v32, u64 = heap_ratio(image)
        print("heap ratio 64-bit/32-bit: %.3f (the whole app after boot: unix port %d bytes, VM %d)" % (ratio, u64, v32))
        r = run_unix(ops, ratio, image)
        report_unix(r)
        bad += ["unix port: " + x for x in check(r, "unix", a.short)]
    for line in bad:
        print("MISSED: " + line)
    print("soak: %s" % ("failed" if bad else "passed"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
