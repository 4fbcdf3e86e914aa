# The update container, one format for app bundles and firmware images:
#
#   ESP32MOTOR-OTA 1\n
#   sig <64 hex: HMAC-SHA256 of the manifest lines below, with ota_key>\n
#   kind bundle|firmware\n          the manifest: one "word value" a line
#   version 0.2.0\n
#   motor_mode four_motor\n
#   mpy 6|none\n                    bundles: the .mpy ABI, none for sources
#   force yes\n                     optional: an older version may replace a newer
#   file <size> <sha256> <path>\n   bundles: one a file, in payload order
#   image <size> <sha256>\n         firmware: the image
#   end\n
#   <payload: the files' bytes one after the other, or the image>
#
# Lines, not JSON: the board reads the manifest a line at a time (a bundle's
# is kept in flash next to its files, not in RAM), and the signature covers
# it byte for byte, so a file's size and hash are as signed as the key, and
# so is "force": a captured update cannot be replayed to downgrade a board.
# HMAC with a shared key rather than a public-key signature: MicroPython has
# SHA-256 built in, and no Ed25519/ECDSA verifier fits a stock board's heap.
import hashlib

from ..compat import const
from ..errors import CommandError

MAGIC = b"ESP32MOTOR-OTA 1\n"
LINE_MAX = const(256)     # one manifest line, bytes
LINES_MAX = const(300)    # manifest lines (a bundle has ~60 files)
HEADER_KEYS = ("kind", "version", "motor_mode", "mpy", "force")
_BLOCK = const(64)        # SHA-256's block size, for HMAC


class Hmac:
    # HMAC-SHA256 (RFC 2104) over data given in pieces.
    def __init__(self, key):
        if len(key) > _BLOCK:
            key = hashlib.sha256(key).digest()
        key = key + bytes(_BLOCK - len(key))
        self._outer = bytes(b ^ 0x5C for b in key)
        self._inner = hashlib.sha256(bytes(b ^ 0x36 for b in key))

    def update(self, data):
        self._inner.update(data)

    def hexdigest(self):
        return hexlify(hashlib.sha256(self._outer + self._inner.digest()).digest())


def hexlify(b):
    return "".join("%02x" % x for x in b)


def _hex64(s):
    return len(s) == 64 and not s.strip("0123456789abcdef")


def check_path(path):
    # A bundle writes only inside the package, by plain relative names.
    ok = path[:11] == "esp32motor/" and not path.strip("abcdefghijklmnopqrstuvwxyz0123456789_./-")
    if not ok or ".." in path or "//" in path or path[-1] == "/":
        raise CommandError("Bad file name in manifest: %r" % path)
    return path


def parse_line(line):
    # One manifest line (text, no newline) -> (word, value); file and image
    # lines give (size, sha256, path or None).
    parts = line.split(" ")
    w = parts[0]
    if w in ("file", "image") and len(parts) == (4 if w == "file" else 3):
        size, sha = parts[1], parts[2]
        if not size.isdigit() or not _hex64(sha):
            raise CommandError("Bad %s line in manifest" % w)
        return w, (int(size), sha, check_path(parts[3]) if w == "file" else None)
    if w in HEADER_KEYS and len(parts) == 2:
        return w, parts[1]
    if w == "end" and len(parts) == 1:
        return w, None
    raise CommandError("Bad manifest line: %r" % line[:40])


def version_tuple(v):
    # "1.2.3" -> (1, 2, 3); anything else cannot be compared.
    try:
        t = tuple(int(x) for x in v.split("."))
    except (ValueError, AttributeError):
        raise CommandError("Bad version %r (want numbers like 0.2.0)" % v)
    if not t:
        raise CommandError("Bad version %r (want numbers like 0.2.0)" % v)
    return t


def build(key, meta, entries, payload_size=None):
    # Host side (tools/ota.py, tests): the container's head for a manifest.
    # meta: {kind, version, motor_mode, mpy}; entries: ("file", size, sha,
    # path) or ("image", size, sha) tuples. -> bytes to send before the payload.
    lines = []
    for k in HEADER_KEYS:
        if k in meta:
            lines.append("%s %s" % (k, meta[k]))
    for e in entries:
        lines.append(" ".join(str(x) for x in e))
    lines.append("end")
    text = "".join(x + "\n" for x in lines).encode()
    h = Hmac(key)
    h.update(text)
    return MAGIC + ("sig %s\n" % h.hexdigest()).encode() + text
