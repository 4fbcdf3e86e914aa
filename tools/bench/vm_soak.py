# The soak in the MicroPython VM (tests/vm/bench.mjs runs this, then awaits
# main()): the package, microdot, the simulated board and soak_app come as a
# ROM filesystem image (tools/bench/soak.py builds it) that the VM holds
# outside its GC heap and mounts at /rom, so their bytecode runs in place as
# a frozen firmware's does from flash.
import gc
import json
import sys

_cfg = json.loads(CONFIG)  # noqa: F821 (set by bench.mjs)


async def main():
    # The runtime's own heap first (a board has one too); soak_app then takes
    # the harness's and the simulated board's share before the app starts.
    import asyncio

    import js

    for _ in range(3):
        gc.collect()
        js.gc()
        await asyncio.sleep_ms(10)
    _cfg["runtime"] = gc.mem_alloc()
    _cfg["first_area"] = gc.mem_alloc() + gc.mem_free() - 128 * 1024 * 1024  # see soak_app._SPLIT
    sys.path[:0] = ["/rom"]
    import soak_app

    await soak_app.main(_cfg)
