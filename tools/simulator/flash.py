# The simulated board's app partitions: two OTA slots and the otadata
# record, in files under <state dir>/flash/, behind a class with the API of
# MicroPython's esp32.Partition (ports/esp32/esp32_partition.c): BOOT,
# RUNNING, find(), info(), readblocks/writeblocks (4 KiB blocks, a write
# without offset erases first), ioctl (4 count, 5 size, 6 erase),
# set_boot(), get_next_update(), mark_app_valid_cancel_rollback(). The
# bootloader's choice follows ESP-IDF with CONFIG_BOOTLOADER_APP_ROLLBACK_ENABLE:
# a new image boots once as "pending verify"; if the app has not marked it
# valid by the next boot, that boot marks it aborted and runs the other one.
# Images are checked as ESP-IDF checks them (valid_image), so a partition a
# failed upload overwrote is never booted.
# MicroPython-compatible, like board.py.
import json
import os

BLOCK = 4096
SIZE = 0x180000  # partitions-4MiB-ota.csv: ota_0 and ota_1, 1.5 MiB each
LABELS = ("ota_0", "ota_1")
_ADDR = {"ota_0": 0x10000, "ota_1": 0x190000}
_EINVAL = -258            # ESP_ERR_INVALID_ARG
_EVALIDATE = -5379        # ESP_ERR_OTA_VALIDATE_FAILED (0x1503)
_ENOENT = 2
APP_DESC_MAGIC = 0xABCD5432  # esp_app_desc_t.magic_word, 32 bytes into the image


def make_image(version, size=64 * 1024, fill=b"\x00"):
    # A stand-in ESP32 app image in the real layout (esp_image_format.h): the
    # 24-byte header (magic 0xE9, one segment, hash appended), the segment
    # header, its data starting with an esp_app_desc_t (magic word, version
    # at byte 48), then the checksum byte at a 16-byte boundary and the
    # SHA-256 of everything before it.
    import hashlib

    desc = bytearray(APP_DESC_MAGIC.to_bytes(4, "little") + bytes(12))
    v = version.encode()[:31]
    desc += v + bytes(256 - len(desc) - len(v))
    n = max(0, size - 24 - 8 - len(desc) - 48)
    data = bytes(desc) + (fill * (n // len(fill) + 1))[:n]
    data += bytes((-len(data)) % 4)
    head = bytearray(24)
    head[0], head[1], head[23] = 0xE9, 1, 1
    out = bytes(head) + (0x3F400020).to_bytes(4, "little") + len(data).to_bytes(4, "little") + data
    c = 0xEF
    for b in data:
        c ^= b
    out += bytes(15 - len(out) % 16) + bytes((c,))
    return out + hashlib.sha256(out).digest()


def image_version(data):
    # The version in an image's app descriptor, or None when it has none.
    if len(data) < 80 or data[0] != 0xE9 or int.from_bytes(data[32:36], "little") != APP_DESC_MAGIC:
        return None
    return bytes(data[48:80]).split(b"\x00")[0].decode()


def valid_image(read):
    # What esp_ota_set_boot_partition checks (esp_image_verify): the header,
    # every segment, the checksum and the appended SHA-256. read(offset, n).
    import hashlib

    head = read(0, 24)
    if head[0] != 0xE9 or not 0 < head[1] <= 16:
        return False
    h = hashlib.sha256(head)
    at, c = 24, 0xEF
    for _ in range(head[1]):
        seg = read(at, 8)
        n = int.from_bytes(seg[4:8], "little")
        if n > SIZE:
            return False
        h.update(seg)
        at += 8
        while n:
            b = read(at, min(n, BLOCK))
            h.update(b)
            for x in b:
                c ^= x
            at += len(b)
            n -= len(b)
    pad = read(at, 16 - at % 16)
    h.update(pad)
    at += len(pad)
    if pad[-1] != c:
        return False
    return head[23] != 1 or read(at, 32) == h.digest()


class SimFlash:
    # One board's app partitions. .Partition is the class the board hands
    # out (its class methods must reach this flash, hence one per board).
    def __init__(self, folder, version="0.0.0"):
        self.folder = folder.rstrip("/") + "/flash"
        self.running = None
        self.largest_write = 0  # the largest buffer written (memory bound)
        self.writes = 0
        flash = self

        class Partition(SimPartition):
            pass

        Partition.flash = flash
        self.Partition = Partition
        try:
            os.stat(self.folder)
        except OSError:
            os.mkdir(self.folder)
        if self._otadata() is None:
            # As esptool leaves it: the image in ota_0, otadata erased.
            self._write("ota_0", 0, make_image(version))
            self._save({"boot": "ota_0", "state": {}})

    # --- storage ---
    def _file(self, label):
        return "%s/%s.bin" % (self.folder, label)

    def read(self, label, offset, n):
        try:
            with open(self._file(label), "rb") as f:
                f.seek(offset)
                b = f.read(n)
        except OSError:
            b = b""
        return b + b"\xff" * (n - len(b))  # erased flash reads 0xFF

    def _write(self, label, offset, data):
        path = self._file(label)
        try:
            f = open(path, "r+b")
        except OSError:
            f = open(path, "wb")
        with f:
            f.seek(0, 2)
            end = f.tell()
            if end < offset:
                f.write(b"\xff" * (offset - end))
            f.seek(offset)
            f.write(data)

    def erase(self, label, offset, n):
        if offset % BLOCK or n % BLOCK:
            raise OSError(_EINVAL)
        self._write(label, offset, b"\xff" * n)

    def program(self, label, offset, data):
        # NOR flash: a write only clears bits, so unerased bytes come out ANDed.
        old = self.read(label, offset, len(data))
        self._write(label, offset, bytes(a & b for a, b in zip(old, data)))
        self.writes += 1
        if len(data) > self.largest_write:
            self.largest_write = len(data)

    def _otadata(self):
        try:
            with open(self.folder + "/otadata.json") as f:
                return json.loads(f.read())
        except (OSError, ValueError):
            return None

    def _save(self, d):
        tmp = self.folder + "/otadata.json.tmp"
        with open(tmp, "w") as f:
            f.write(json.dumps(d))
        os.rename(tmp, self.folder + "/otadata.json")

    def otadata(self):
        return self._otadata() or {"boot": "ota_0", "state": {}}

    # --- the bootloader ---
    def boot(self):
        # At reset: -> the label of the partition that runs.
        d = self.otadata()
        sel = d["boot"]
        st = d["state"]
        if st.get(sel) == "new":
            st[sel] = "pending"
        elif st.get(sel) == "pending":
            st[sel] = "aborted"  # never marked valid: roll back
            other = LABELS[1 - LABELS.index(sel)]
            if st.get(other) != "aborted" and valid_image(lambda at, n: self.read(other, at, n)):
                sel = d["boot"] = other
        self._save(d)
        self.running = sel
        return sel

    def set_boot(self, label):
        if not valid_image(lambda at, n: self.read(label, at, n)):
            raise OSError(_EVALIDATE)  # esp_ota_set_boot_partition validates the image
        d = self.otadata()
        d["boot"] = label
        d["state"][label] = "new"
        self._save(d)

    def mark_valid(self):
        d = self.otadata()
        d["state"][self.running or self.boot()] = "valid"
        self._save(d)

    def version(self, label):
        return image_version(self.read(label, 0, 80))


class SimPartition:
    BOOT = 0
    RUNNING = 1
    TYPE_APP = 0
    TYPE_DATA = 1
    flash = None  # set on each board's subclass

    def __init__(self, id_or_label, block_size=BLOCK):
        f = self.flash
        if id_or_label == self.BOOT:
            label = f.otadata()["boot"]
        elif id_or_label == self.RUNNING:
            label = f.running or f.boot()
        elif id_or_label in LABELS:
            label = id_or_label
        elif isinstance(id_or_label, int):
            raise ValueError
        else:
            raise OSError(_ENOENT)
        self.label = label
        self.block_size = block_size

    @classmethod
    def find(cls, type=0, subtype=255, label=None):
        if type != cls.TYPE_APP:
            return []
        return [cls(n) for n in LABELS if label in (None, n)]

    def info(self):
        return (self.TYPE_APP, 0x10 + LABELS.index(self.label), _ADDR[self.label], SIZE, self.label, False)

    def readblocks(self, block_num, buf, offset=0):
        n = len(buf)
        buf[:] = self.flash.read(self.label, block_num * self.block_size + offset, n)

    def writeblocks(self, block_num, buf, offset=None):
        at = block_num * self.block_size
        if offset is None:
            self.flash.erase(self.label, at, len(buf))  # a plain write erases first
        else:
            at += offset
        self.flash.program(self.label, at, bytes(buf))

    def ioctl(self, cmd, arg):
        if cmd in (1, 2, 3):
            return 0
        if cmd == 4:
            return SIZE // self.block_size
        if cmd == 5:
            return self.block_size
        if cmd == 6:
            self.flash.erase(self.label, arg * BLOCK, BLOCK)
            return 0
        return None

    def set_boot(self):
        self.flash.set_boot(self.label)

    def get_next_update(self):
        return type(self)(LABELS[1 - LABELS.index(self.label)])

    @classmethod
    def mark_app_valid_cancel_rollback(cls):
        cls.flash.mark_valid()
