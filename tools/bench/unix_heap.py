# Runs under the MicroPython unix port (heap_bench.py starts it with the
# package and microdot as .mpy, as deployed): the whole application on the
# simulated board, serving two real requests over loopback, then the heap
# it holds after gc.collect(). 64-bit, so larger than a board's 32-bit heap.
# Prints one "BENCH <json>" line.
#   micropython unix_heap.py PORT STATE_DIR [ROM_IMAGE]
# With ROM_IMAGE (tools/bench/soak.py) the modules come from that ROM
# filesystem image, run in place as the VM's "ROM filesystem image" rows do:
# the port has no ROM partition, so the image is read into the heap before
# anything is measured, and the figure is the app's objects alone.
import asyncio
import gc
import json
import sys
import time

if len(sys.argv) > 3:
    import vfs

    with open(sys.argv[3], "rb") as f:
        _IMAGE = f.read()
    vfs.mount(vfs.VfsRom(_IMAGE), "/rom")
    sys.path.insert(0, "/rom")

from simulator import board as simboard  # noqa: E402
from simulator import stbus_model  # noqa: E402


async def get(port, path):
    r, w = await asyncio.open_connection("127.0.0.1", port)
    w.write(b"GET " + path + b" HTTP/1.1\r\nHost: x\r\n\r\n")
    await w.drain()
    n = len(await r.read(4096))
    w.close()
    await w.wait_closed()
    return n


def used():
    gc.collect()
    gc.collect()
    return gc.mem_alloc()


async def main(port, storage):
    board = simboard.SimBoard(storage, servos=(1, 2, 3), http_port=port)
    board.factory_settings = {"radio_mode": "wifi", "wifi_ssid": "simulated"}
    board.stbus = stbus_model.VirtualBus((1, 2, 3), clock=board.clock.ticks_ms)
    logs = []
    before = used()
    from esp32motor import app as app_mod

    a = app_mod.App(board, log=logs.append)
    task = asyncio.create_task(a.run())
    t0 = time.ticks_ms()
    while not any(line.startswith("HTTP on") for line in logs):
        await asyncio.sleep_ms(20)
        if task.done() or time.ticks_diff(time.ticks_ms(), t0) > 20000:
            break
    served = [await get(port, b"/motors?a=10&b=-10"), await get(port, b"/state")]
    samples = []
    for _ in range(9):  # what the tasks hold in flight varies: sampled while they run
        await asyncio.sleep_ms(100)
        del logs[:]
        del board.stbus.received[:]
        samples.append(used() - before)
    samples.sort()
    print("BENCH " + json.dumps({"app": samples[len(samples) // 2], "low": samples[0], "high": samples[-1],
                                 "served": served, "failure": repr(a.failure) if a.failure else None,
                                 "heap": gc.mem_alloc() + gc.mem_free()}))
    a.stop("shutdown")
    await asyncio.sleep_ms(50)
    a.shutdown()


asyncio.run(main(int(sys.argv[1]), sys.argv[2]))
