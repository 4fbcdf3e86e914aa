# Over-the-air updates (loaded on first use: an upload, GET /ota, the
# console's `ota`). One flow for both kinds: read the signed manifest, check
# it (signature, kind, motor mode, .mpy ABI, version, room), stream the
# payload with bounded memory, verify, then switch with one atomic step:
#   bundle    files staged in <storage>/ota/new, each hashed as written and
#             again read back; the folder is renamed to its slot and the
#             boot record (appslot.py) replaced to point at it
#   firmware  4 KiB blocks into the next OTA partition through the board's
#             partition calls (hw/device.py wraps esp32.Partition), hashed,
#             read back, then set as the boot partition
# The update then boots on probation (appslot.py): confirm() once the app
# serves; anything else rolls back. Refusals raise CommandError and leave the
# running app, the boot record and the boot partition as they were.
import asyncio
import hashlib
import os

from .. import VERSION
from ..clients import same
from ..compat import const
from ..errors import CommandError
from . import appslot
from .format import MAGIC, LINE_MAX, LINES_MAX, Hmac, hexlify, parse_line, version_tuple
from .status import MPY, note, switch

CHUNK = const(1024)        # bytes read from the socket at a time
_BLOCK = const(4096)       # a flash erase block
_STALL_S = const(10)       # an upload that sends nothing this long is dropped
_STAGE = "new"
_MANIFEST = "MANIFEST"


class Body:
    # The request body, read in bounded pieces: at most CHUNK bytes at a
    # time, never past Content-Length; ending early or stalling is CommandError.
    def __init__(self, stream, length, progress):
        self.s = stream
        self.length = length
        self.got = 0
        self.buf = b""
        self.peak = 0  # the largest piece held at once (tests assert on it)
        self.progress = progress  # the app's ota_busy: GET /ota shows it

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
        self.progress["received"] = self.got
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
    if not same(mac.hexdigest(), sig[4:]):
        raise CommandError("Bad signature: the update was not signed with this board's ota_key", 403)
    return meta


def check(app, meta, kind):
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
    if version_tuple(v) < version_tuple(VERSION) and meta.get("force") != "yes":
        raise CommandError("Version %s is older than the running %s (tools/ota.py --force signs it to install"
                           " anyway)" % (v, VERSION), 409)


def _key(app):
    key = app.settings.get("ota_key")
    if not key:
        raise CommandError("Updates are off: set ota_key first (console: set ota_key <key>)", 403)
    return key.encode()


async def receive(app, stream, length, kind):
    # The HTTP route's body: -> the answer's dict. CommandError on any refusal,
    # with nothing changed.
    if not length:
        raise CommandError("Content-Length required (the upload's exact size)", 411)
    key = _key(app)
    if app.ota_busy is not None:
        raise CommandError("An update is already being received", 409)
    app.ota_busy = progress = {"kind": kind, "received": 0, "total": length}
    body = Body(stream, length, progress)
    try:
        if kind == "bundle":
            r = await _bundle(app, body, key)
        else:
            from .firmware import install  # loaded on first use: firmware images

            r = await install(app, body, key)
        note(app, "ok", "installed %s %s, rebooting into it on probation" % (kind, r["version"]))
        return r
    except CommandError as e:
        note(app, "refused", e.message)
        if e.status != 408:  # read the rest, so the client gets the answer, not a reset
            try:
                while await body.read(CHUNK):
                    pass
            except CommandError:
                pass
        raise
    finally:
        app.ota_peak = body.peak
        app.ota_busy = None


def sizes(meta, body, manifest=None):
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


async def _bundle(app, body, key):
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
        check(app, meta, "bundle")
        with open(stage + "/" + _MANIFEST, "rb") as man:
            sizes(meta, body, man)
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
    switch(app, app=slot, prev=rec.get("app") or "", trial=trial, updated="bundle")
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
