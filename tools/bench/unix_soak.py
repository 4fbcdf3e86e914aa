# The soak under the MicroPython unix port, at a hard heap cap
# (tools/bench/soak.py starts it as `micropython -X heapsize=N unix_soak.py
# CONFIG_FILE IMAGE`): the package, microdot, the simulated board and
# soak_app come from the same ROM filesystem image as the VM's. The port
# has no ROM partition, so the image is read into the heap first (soak.py
# adds its size to the cap) and its bytecode runs in place from there.
import gc
import json
import sys

import vfs

with open(sys.argv[2], "rb") as f:
    _IMAGE = f.read()
vfs.mount(vfs.VfsRom(_IMAGE), "/rom")
gc.collect()
gc.collect()
_runtime = gc.mem_alloc()  # the runtime and the image, before the harness
sys.path.insert(0, "/rom")

import asyncio  # noqa: E402

import soak_app  # noqa: E402

with open(sys.argv[1]) as f:
    _cfg = json.load(f)
_cfg["runtime"] = _runtime
asyncio.run(soak_app.main(_cfg))
