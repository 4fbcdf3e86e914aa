# Over-the-air updates (loaded on first use: an upload, GET /ota, the
# console's `ota`). One flow for both kinds: read the signed manifest, check
# it (signature, kind, motor mode, .mpy ABI, version, room), stream the
# payload with bounded memory, verify, then switch with one atomic step:
#   bundle    files staged in <storage>/ota/new, each hashed as written and
#             again read back; the folder is renamed to its slot and the
#             boot record (appslot.py) replaced to point at it
#   firmware  4 KiB blocks into the next OTA partition (the board's
#             Partition class, esp32.Partition's API), hashed, read back,
#             then set_boot()
# The update then boots on probation (appslot.py): confirm() once the app
# serves; anything else rolls back. Refusals raise CommandError and leave the
# running app, the boot record and the boot partition as they were.
import asyncio
import hashlib
import os
import sys

from . import VERSION, appslot
from .compat import const
from .errors import CommandError
from .ota_format import MAGIC, LINE_MAX, LINES_MAX, Hmac, hexlify, parse_line, same, version_tuple

CHUNK = const(1024)        # bytes read from the socket at a time
_BLOCK = const(4096)       # a flash erase block (Partition.ioctl(5))
_STALL_S = const(10)       # an upload that sends nothing this long is dropped
PROBATION_MS = const(60000)  # an update must reach "serving" this soon
_STAGE = "new"
_MANIFEST = "MANIFEST"
_MPY = getattr(sys.implementation, "_mpy", None)
MPY = None if _MPY is None else _MPY & 0xFF  # .mpy major version, None: CPython
busy = None  # the upload in progress: {"kind", "received", "total"}


class Body:
    # The request body, read in bounded pieces: at most CHUNK bytes at a
    # time, never past Content-Length; ending early or stalling is CommandError.
    def __init__(self, stream, length):
        self.s = stream
        self.length = length
        self.got = 0
        self.buf = b""
        self.peak = 0  # the largest piece held at once (tests assert on it)

    async def _more(self, n):
        left = self.length - self.got - len(self.buf)
        if left <= 0:
            return False
        try:
            b = await asyncio.wait_for(self.s.read(min(n, left)), _STALL_S)
        except asyncio.TimeoutError:
            raise CommandError("Upload stalled: no data for %d s" % _STALL_S, 408)
        if not b:
            return False
        self.buf += b
        if len(self.buf) > self.peak:
            self.peak = len(self.buf)
        return True

    async def readline(self):
        while True:
            i = self.buf.find(b"\n")
            if i >= 0:
                line, self.buf = self.buf[:i + 1], self.buf[i + 1:]
                self.got += len(line)
                return line
            if len(self.buf) > LINE_MAX or not await self._more(LINE_MAX):
                raise CommandError("Not an update: the manifest is cut or has a line over %d bytes" % LINE_MAX)

    async def read(self, n):
        # Up to n bytes; b"" when the client stopped sending.
        if not self.buf and not await self._more(n):
            return b""
        b, self.buf = self.buf[:n], self.buf[n:]
        self.got += len(b)
        if busy is not None:
            busy["received"] = self.got
        return b


async def read_manifest(body, key, kind, sink=None):
    # -> the manifest's header values and entries' total size; file lines
    # go to sink(line) (a bundle keeps them in flash). The signature is
    # checked before anything is written anywhere but the staging folder.
    if await body.readline() != MAGIC:
        raise CommandError("Not an update (build it with tools/ota.py)")
    sig = (await body.readline()).decode().strip()
    if sig[:4] != "sig ":
        raise CommandError("Update has no signature line")
    mac = Hmac(key)
    meta = {"files": 0, "size": 0}
    for _ in range(LINES_MAX):
        raw = await body.readline()
        mac.update(raw)
        try:
            word, v = parse_line(raw.decode().rstrip("\n"))
        except UnicodeError:
            raise CommandError("Bad manifest line (not UTF-8)")
        if word == "end":
            break
        if word == "kind" and v != kind:
            raise CommandError("This is a %s, not a %s (POST it to /ota/%s)" % (v, kind, v))
        if word == "file" or word == "image":
            if (word == "file") != (kind == "bundle"):
                raise CommandError("A %s update cannot hold %s lines" % (kind, word))
            meta["files"] += 1
            meta["size"] += v[0]
            if word == "image":
                meta["image"] = v
            elif sink:
                sink(raw)
        else:
            meta[word] = v
    else:
        raise CommandError("Manifest has more than %d lines" % LINES_MAX)
    if not same(sig[4:], mac.hexdigest()):
        raise CommandError("Bad signature: the update was not signed with this board's ota_key", 403)
    return meta


def check(app, meta, kind, force):
    # The signed values against this board.
    if meta.get("kind") != kind:
        raise CommandError("This is a %s, not a %s (POST it to /ota/%s)" % (
            meta.get("kind"), kind, meta.get("kind")))
    mode = app.cfg.motor_mode
    if meta.get("motor_mode") != mode:
        raise CommandError("Built for %s, this board runs %s" % (meta.get("motor_mode"), mode), 409)
    if kind == "bundle":
        want = "none" if MPY is None else str(MPY)
        if meta.get("mpy") != want:
            raise CommandError("Bundle is compiled for .mpy %s, this board needs %s" % (meta.get("mpy"), want), 409)
        if not meta["files"]:
            raise CommandError("Bundle lists no files")
    elif "image" not in meta:
        raise CommandError("Firmware update has no image line")
    v = meta.get("version")
    if version_tuple(v) < version_tuple(VERSION) and not force:
        raise CommandError("Version %s is older than the running %s (add force=1 to install it anyway)" % (v, VERSION), 409)


def _key(app):
    key = app.settings.get("ota_key")
    if not key:
        raise CommandError("Updates are off: set ota_key first (console: set ota_key <key>)", 403)
    return key.encode()


def _begin(kind, length):
    global busy
    if busy is not None:
        raise CommandError("An update is already being received", 409)
    busy = {"kind": kind, "received": 0, "total": length}


async def receive(app, stream, length, kind, force=False):
    # The HTTP route's body: -> the answer's dict. CommandError on any refusal,
    # with nothing changed.
    global busy
    if not length:
        raise CommandError("Content-Length required (the upload's exact size)", 411)
    key = _key(app)
    _begin(kind, length)
    body = Body(stream, length)
    try:
        if kind == "bundle":
            r = await _bundle(app, body, key, force)
        else:
            r = await _firmware(app, body, key, force)
        _note(app, "ok", "installed %s %s, rebooting into it on probation" % (kind, r["version"]))
        return r
    except CommandError as e:
        _note(app, "refused", e.message)
        if e.status != 408:  # read the rest, so the client gets the answer, not a reset
            try:
                while await body.read(CHUNK):
                    pass
            except CommandError:
                pass
        raise
    finally:
        app.ota_peak = body.peak
        busy = None


def _note(app, what, text):
    app.ota_last = what + ": " + text
    app.log("ota: " + text)


def _sizes(meta, body, manifest=None):
    # The Content-Length must be exactly the head read so far plus the
    # payload; a shorter one names the file it ends in (from the manifest).
    want = body.got + meta["size"]
    if body.length < want:
        at = body.got
        for raw in manifest or ():
            size, _, path = parse_line(raw.decode().rstrip("\n"))[1]
            if at == body.length:
                raise CommandError("%s is listed in the manifest but missing from the upload" % path)
            if at + size > body.length:
                raise CommandError("Upload truncated in %s (%d of %d bytes)" % (path, body.length - at, size))
            at += size
        raise CommandError("Upload truncated (%d of %d bytes)" % (body.length, want))
    if body.length > want:
        raise CommandError("Upload is longer than its manifest says (%d bytes, manifest %d)" % (body.length, want))


# --- app bundles ---------------------------------------------------------
def _isdir(path):
    try:
        return os.stat(path)[0] & 0x4000 != 0
    except OSError:
        return False


def rmtree(path):
    if not _isdir(path):
        try:
            os.remove(path)
        except OSError:
            pass
        return
    for n in os.listdir(path):
        rmtree(path + "/" + n)
    os.rmdir(path)


def _makedirs(path):
    p = ""
    for part in path.split("/"):
        p = p + "/" + part if p or path[0] == "/" else part
        if part and not _isdir(p):
            os.mkdir(p)


def _free(folder):
    try:
        s = os.statvfs(folder)
        return s[0] * s[3]
    except (OSError, AttributeError):
        return None


def _clean(folder, keep):
    # Slots no record points at: a power cut after a rename, old versions.
    base = folder.rstrip("/") + "/" + appslot.OTA_DIR
    for n in os.listdir(base) if _isdir(base) else ():
        if n not in keep:
            rmtree(base + "/" + n)


async def _bundle(app, body, key, force):
    folder = app.board.storage
    rec = app.boot.rec if app.boot else appslot.load(folder)
    keep = [s for s in (rec.get("app"), rec.get("prev")) if s]
    _clean(folder, keep)
    base = folder.rstrip("/") + "/" + appslot.OTA_DIR
    stage = base + "/" + _STAGE
    _makedirs(stage)
    try:
        with open(stage + "/" + _MANIFEST, "wb") as man:
            meta = await read_manifest(body, key, "bundle", man.write)
        check(app, meta, "bundle", force)
        with open(stage + "/" + _MANIFEST, "rb") as man:
            _sizes(meta, body, man)
        free = _free(folder)
        if free is not None and free < meta["size"] + 16 * _BLOCK:
            raise CommandError("Not enough flash for the bundle (%d bytes free, %d needed)" % (free, meta["size"]), 413)
        names = []
        with open(stage + "/" + _MANIFEST, "rb") as man:
            for raw in man:
                word, (size, sha, path) = parse_line(raw.decode().rstrip("\n"))
                if word == "file":
                    await _file(body, stage, path, size, sha)
                    names.append(path)
        for need in ("esp32motor/__init__", "esp32motor/main", "esp32motor/app"):
            if need + ".py" not in names and need + ".mpy" not in names:
                raise CommandError("Bundle has no %s module: it could not boot" % need)
        # The switch: a rename, then the record (each one atomic step; a
        # power cut between them leaves an unused folder _clean removes).
        slot = _slot_name(keep)
        os.rename(stage, base + "/" + slot)
    except BaseException:
        rmtree(stage)
        if not os.listdir(base):  # a refusal leaves no trace, not even the folder
            os.rmdir(base)
        raise
    trial = {"kind": "bundle", "version": meta["version"], "from": VERSION, "booted": False}
    _switch(app, app=slot, prev=rec.get("app") or "", trial=trial, updated="bundle")
    _clean(folder, [slot] + [s for s in (rec.get("app"),) if s])
    return {"ok": True, "kind": "bundle", "version": meta["version"], "files": meta["files"],
            "bytes": meta["size"], "rebooting": True}


def _slot_name(taken):
    n = 1
    while "app%d" % n in taken:
        n += 1
    return "app%d" % n


async def _file(body, stage, path, size, sha):
    # One file: written as it arrives, hashed, then read back from flash.
    dst = stage + "/" + path
    _makedirs(dst.rsplit("/", 1)[0])
    h = hashlib.sha256()
    left = size
    with open(dst, "wb") as f:
        while left:
            b = await body.read(min(CHUNK, left))
            if not b:
                if left == size:
                    raise CommandError("%s is listed in the manifest but missing from the upload" % path)
                raise CommandError("Upload truncated in %s (%d of %d bytes)" % (path, size - left, size))
            h.update(b)
            f.write(b)
            left -= len(b)
    if hexlify(h.digest()) != sha:
        raise CommandError("%s does not match its SHA-256 in the manifest" % path)
    h = hashlib.sha256()
    buf = bytearray(CHUNK)
    with open(dst, "rb") as f:
        while True:
            n = f.readinto(buf)
            if not n:
                break
            h.update(memoryview(buf)[:n])
    if hexlify(h.digest()) != sha:
        raise CommandError("%s reads back wrong from flash" % path, 500)


def _switch(a, **kw):
    # The boot record's update keys, in one atomic replace (appslot.save).
    boot = a.boot
    if boot is None:  # an app started without run(): the record all the same
        from .safemode import Boot

        boot = a.boot = Boot(a.board.storage, a.log)
    boot.update(result=None, fw_rollback=None, **kw)


# --- firmware images -----------------------------------------------------
def partitions(app):
    # -> (running, next) Partition objects; CommandError on a board without the
    # OTA partition layout (stock images have one app partition).
    P = app.board.partition()
    if P is None:
        raise CommandError("This board has no OTA partitions (flash an OTA image by cable once)", 409)
    cur = P(P.RUNNING)
    try:
        return P, cur, cur.get_next_update()
    except OSError:
        raise CommandError("This firmware has no second app partition (flash an OTA image by cable once)", 409)


async def _firmware(app, body, key, force):
    P, cur, nxt = partitions(app)
    meta = await read_manifest(body, key, "firmware")
    check(app, meta, "firmware", force)
    _sizes(meta, body)
    size, sha = meta["image"][0], meta["image"][1]
    room = nxt.ioctl(4, 0) * nxt.ioctl(5, 0)
    if size > room:
        raise CommandError("Image is %d bytes, partition %s holds %d" % (size, nxt.info()[4], room), 413)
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
            nxt.writeblocks(block, buf)  # erases the block, then writes it
            block += 1
            fill = 0
            await asyncio.sleep(0)
    if hexlify(h.digest()) != sha:
        raise CommandError("Image does not match its SHA-256 in the manifest")
    h = hashlib.sha256()
    for i in range(block):
        nxt.readblocks(i, buf)
        h.update(mv[:min(_BLOCK, size - i * _BLOCK)])
    if hexlify(h.digest()) != sha:
        raise CommandError("Image reads back wrong from partition %s" % nxt.info()[4], 500)
    try:
        nxt.set_boot()  # ESP-IDF checks the image here; the boot choice changes only if it is valid
    except OSError as e:
        raise CommandError("The image is not a bootable ESP32 app (set_boot: %s)" % e)
    rec = app.boot.rec if app.boot else {}
    trial = {"kind": "firmware", "version": meta["version"], "from": VERSION, "booted": False,
             "part": nxt.info()[4], "was": cur.info()[4]}
    if rec.get("app"):
        trial["app"] = rec["app"]
    _switch(app, app=None, prev=None, trial=trial, updated="firmware")
    return {"ok": True, "kind": "firmware", "version": meta["version"], "bytes": size,
            "partition": nxt.info()[4], "rebooting": True}


# --- status, probation, rollback ------------------------------------------
def status(app):
    rec = app.boot.rec if app.boot else {}
    t = rec.get("trial")
    r = {"version": VERSION, "probation": bool(t), "last_result": getattr(app, "ota_last", None) or rec.get("result"),
         "app": rec.get("app") or "deployed", "rollback": _rollback_target(app, rec), "mpy": MPY,
         "motor_mode": app.cfg.motor_mode, "enabled": bool(app.settings.get("ota_key"))}
    if t:
        r["probation_from"] = t.get("from")
    if busy is not None:
        r["progress"] = dict(busy)
    P = app.board.partition()
    if P is not None:
        try:
            r["partition"] = {"running": P(P.RUNNING).info()[4], "boot": P(P.BOOT).info()[4]}
        except OSError:
            pass
    return r


def _rollback_target(app, rec):
    if rec.get("updated") == "firmware":
        return "firmware"
    if "prev" in rec:
        return "bundle"
    return None


def rollback(app):
    # GET /ota/rollback, console `ota rollback`: back to what ran before the
    # last update, then reboot. -> the answer's dict.
    rec = app.boot.rec if app.boot else appslot.load(app.board.storage)
    what = _rollback_target(app, rec)
    if what is None:
        raise CommandError("Nothing to roll back to: no update was installed over the air", 409)
    if busy is not None:
        raise CommandError("An update is being received", 409)
    if what == "firmware":
        P, cur, nxt = partitions(app)
        try:
            nxt.set_boot()
        except OSError as e:
            raise CommandError("Partition %s holds no bootable firmware (%s)" % (nxt.info()[4], e), 409)
        to = nxt.info()[4]
        # set_boot makes it a new image again: it boots on probation
        _switch(app, updated=None, trial={
            "kind": "firmware", "version": "rollback", "from": VERSION, "booted": False,
            "part": to, "was": cur.info()[4]})
    else:
        prev = rec["prev"]
        _switch(app, app=prev or None, prev=None, trial=None, updated=None)
        to = prev or "deployed"
    _note(app, "ok", "rolled back to %s, rebooting" % to)
    return {"ok": True, "rollback": what, "to": to, "rebooting": True}


def confirm(app):
    # The app serves: the running firmware is marked valid (harmless on
    # every boot, ESP-IDF says; needed after a rollback too) and an update
    # on probation is kept.
    P = app.board.partition()
    if P is not None:
        try:
            P.mark_app_valid_cancel_rollback()
        except OSError as e:  # -261: a bootloader built without rollback
            app.log("ota: mark_app_valid_cancel_rollback: %s" % e)
    boot = app.boot
    t = boot.rec.get("trial") if boot else None
    if not t or not t.get("booted"):
        return
    boot.update(trial=None, result="ok: %s %s is healthy (was %s)" % (t.get("kind"), t.get("version"), t.get("from")))
    app.ota_last = None
    app.state.probation = False
    app.state.notify("ota")
    app.log("ota: version %s passed probation" % VERSION)


async def probation(app):
    # An update on probation that does not serve within PROBATION_MS resets
    # the board (the boot then rolls back).
    board = app.board
    waited = 0
    while waited < PROBATION_MS:
        await board.sleep_ms(500)
        waited += 500
        t = app.boot.rec.get("trial")
        if not t:
            return
    app.log("ota: version %s did not reach serving within %d s, rolling back" % (VERSION, PROBATION_MS // 1000))
    app.stop("reboot")


def firmware_rollback(app):
    # At boot after a failed firmware trial (appslot.decide): a bootloader
    # without rollback runs the failed image again, so go back to the old
    # partition here. -> True when the board must reset into it.
    fr = app.boot.rec.get("fw_rollback")
    app.boot.update(fw_rollback=None)
    P = app.board.partition()
    if not fr or P is None:
        return False
    try:
        if P(P.RUNNING).info()[4] != fr[0]:
            return False  # the bootloader went back by itself
        P(fr[1]).set_boot()
    except OSError as e:
        app.log("ota: cannot return to partition %s (%s)" % (fr[1], e))
        return False
    app.log("ota: firmware in %s failed on probation, booting %s again" % (fr[0], fr[1]))
    return True
