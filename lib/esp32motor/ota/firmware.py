# Over-the-air updates: a firmware image into the next OTA partition (receive.py
# loads this for POST /ota/firmware). 4 KiB blocks through the board's
# partition calls (hw/device.py, on esp32.Partition): each erased and
# written as it fills, hashed, the whole read back, and only then set_boot.
import asyncio
import hashlib

from .. import VERSION
from ..compat import const
from ..errors import CommandError
from .format import hexlify
from .receive import CHUNK, check, read_manifest, sizes
from .status import partitions, switch

_BLOCK = const(4096)  # a flash erase block, the board's write_block unit


async def install(app, body, key):
    board = app.board
    cur, nxt = partitions(app)
    meta = await read_manifest(body, key, "firmware")
    check(app, meta, "firmware")
    sizes(meta, body)
    size, sha = meta["image"][0], meta["image"][1]
    room = board.partition_size(nxt)
    if size > room:
        raise CommandError("Image is %d bytes, partition %s holds %d" % (size, nxt, room), 413)
    buf = bytearray(_BLOCK)
    mv = memoryview(buf)
    h = hashlib.sha256()
    block = fill = 0
    left = size
    while left:
        b = await body.read(min(CHUNK, left, _BLOCK - fill))
        if not b:
            raise CommandError("Upload truncated (%d of %d image bytes)" % (size - left, size))
        n = len(b)
        mv[fill:fill + n] = b
        h.update(b)
        fill += n
        left -= n
        if fill == _BLOCK or not left:
            for i in range(fill, _BLOCK):  # the last block: erased flash reads 0xFF
                buf[i] = 0xFF
            board.write_block(nxt, block, buf)  # erases the block, then writes it
            block += 1
            fill = 0
            await asyncio.sleep(0)
    if hexlify(h.digest()) != sha:
        raise CommandError("Image does not match its SHA-256 in the manifest")
    h = hashlib.sha256()
    for i in range(block):
        board.read_block(nxt, i, buf)
        h.update(mv[:min(_BLOCK, size - i * _BLOCK)])
    if hexlify(h.digest()) != sha:
        raise CommandError("Image reads back wrong from partition %s" % nxt, 500)
    try:
        board.set_boot(nxt)  # ESP-IDF checks the image here; the boot choice changes only if it is valid
    except OSError as e:
        raise CommandError("The image is not a bootable ESP32 app (set_boot: %s)" % e)
    rec = app.boot.rec if app.boot else {}
    trial = {"kind": "firmware", "version": meta["version"], "from": VERSION, "booted": False,
             "part": nxt, "was": cur}
    if rec.get("app"):
        trial["app"] = rec["app"]
    switch(app, app=None, prev=None, trial=trial, updated="firmware")
    return {"ok": True, "kind": "firmware", "version": meta["version"], "bytes": size,
            "partition": nxt, "rebooting": True}
