# Runs inside the MicroPython VM (tests/vm/bench.mjs loads it, then awaits
# main()): the codec and bus cases of cases.py on the .mpy package, so the
# C core and the driver are also seen against MicroPython, the interpreter
# the board runs. CONFIG (JSON) = {"seconds": s}; prints one "BENCH <json>".
import json
import sys

sys.path[:0] = ["/proj/lib", "/proj/tools", "/proj/bench"]
cfg = json.loads(CONFIG)  # noqa: F821 (set by bench.mjs)


async def main():
    import asyncio

    import cases
    from simulator.stbus_model import VirtualBus, VirtualStream

    from esp32motor.st3215 import api as p
    from esp32motor.st3215.bus import Bus
    from esp32motor.st3215.driver import Driver

    secs = cfg["seconds"]
    codec = {}
    for name, fn in cases.codec_cases(p).items():
        codec[name] = cases.rate(fn, secs)
    cases.no_yield(asyncio)
    bus = await cases.bus_times(p, Driver, Bus, VirtualBus, VirtualStream, secs)
    print("BENCH " + json.dumps({"codec": codec, "bus": bus}))
