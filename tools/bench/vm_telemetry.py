# Runs inside the MicroPython VM (tests/vm/bench.mjs): the driver's time per
# 16-servo telemetry cycle with the Python codec, one "BENCH <json>" line.
import json
import sys

sys.path[:0] = ["/proj/lib", "/proj/tools", "/proj/bench"]
cfg = json.loads(CONFIG)  # noqa: F821 (set by bench.mjs)


async def main():
    import asyncio

    from cases import cycle_time, no_yield
    from esp32motor.st3215.bus import Bus
    from esp32motor.st3215.driver import Driver
    from simulator.stbus_model import VirtualBus, VirtualStream

    no_yield(asyncio)
    t = await cycle_time(Driver, Bus, VirtualBus, VirtualStream, None, cfg.get("seconds", 0.5))
    print("BENCH " + json.dumps({"cycle_s": t}))
