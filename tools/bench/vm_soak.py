# The soak in the MicroPython VM (tests/vm/bench.mjs runs this, then awaits
# main()): the package, microdot, the simulated board and soak_app come as a
# ROM filesystem image (tools/bench/soak.py builds it) that the VM holds
# outside its GC heap and mounts at /rom, so their bytecode runs in place as
# a frozen firmware's does from flash.
import json
import sys

sys.path[:0] = ["/rom"]
import soak_app  # noqa: E402

_cfg = json.loads(CONFIG)  # noqa: F821 (set by bench.mjs)


async def main():
    await soak_app.main(_cfg)
