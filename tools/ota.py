#!/usr/bin/env python3
# Update a board over WiFi: build and sign an app bundle from this tree (or
# sign a firmware image), upload it to POST /ota/bundle or /ota/firmware with
# a progress bar, wait for the board to come back and pass probation, and
# say which version it runs. The container format is lib/esp32motor/ota/format.py.
import argparse
import hashlib
import http.client
import json
import os
import re
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(_HERE)
sys.path.insert(0, _HERE)
sys.path.insert(0, os.path.join(ROOT, "lib"))

import deploy  # noqa: E402
import frozen  # noqa: E402
from esp32motor.ota.format import build  # noqa: E402

_PIECE = 4096


def parse_args(argv=None):
    p = argparse.ArgumentParser(description="Update a board over WiFi (signed app bundle or firmware image).")
    p.add_argument("--host", required=True, help="HOST[:PORT] of the board, e.g. esp32-motor.local")
    p.add_argument("--key", required=True, help="the board's ota_key (the signing key)")
    p.add_argument("--token", default=None, help="the board's api_token, when it has one")
    p.add_argument("--firmware", metavar="IMAGE", default=None,
                   help="a firmware image (make firmware's firmware.bin) instead of an app bundle")
    p.add_argument("--motors", choices=("four", "two"), default=None,
                   help="the motor mode it is built for (default: the board's; for --firmware, from the file name)")
    p.add_argument("--force", action="store_true",
                   help="install an older version than the board runs (signed into the manifest)")
    p.add_argument("--dry-run", action="store_true", help="show what would be sent, send nothing")
    p.add_argument("--lib", default=os.path.join(ROOT, "lib"), help="the folder holding the esp32motor package")
    p.add_argument("--wait", type=float, default=120, help="seconds to wait for the board to come back healthy")
    return p.parse_args(argv)


class Board:
    def __init__(self, host, token=None, timeout=30):
        h, _, port = host.partition(":")
        self.host, self.port = h, int(port or 80)
        self.token = token
        self.timeout = timeout

    def headers(self):
        return {"Authorization": "Bearer " + self.token} if self.token else {}

    def get(self, path):
        # -> (status, JSON body)
        c = http.client.HTTPConnection(self.host, self.port, timeout=self.timeout)
        try:
            c.request("GET", path, headers=self.headers())
            r = c.getresponse()
            return r.status, json.loads(r.read() or b"null")
        finally:
            c.close()

    def post(self, path, head, parts, total, progress):
        # Streams head then each (file, size) part; -> (status, JSON body).
        c = http.client.HTTPConnection(self.host, self.port, timeout=self.timeout)
        try:
            c.putrequest("POST", path)
            for k, v in self.headers().items():
                c.putheader(k, v)
            c.putheader("Content-Type", "application/octet-stream")
            c.putheader("Content-Length", str(total))
            c.endheaders()
            sent = 0
            try:
                c.send(head)
                sent += len(head)
                progress(sent, total)
                for path_, _size in parts:
                    with open(path_, "rb") as f:
                        while True:
                            b = f.read(_PIECE)
                            if not b:
                                break
                            c.send(b)
                            sent += len(b)
                            progress(sent, total)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the board refused early: its answer says why
            r = c.getresponse()
            return r.status, json.loads(r.read() or b"null")
        finally:
            c.close()


_shown = [None]


def bar(sent, total, out=sys.stderr):
    width = 30
    n = width * sent // total if total else width
    pct = 100 * sent // max(total, 1)
    if pct == _shown[0]:
        return
    _shown[0] = pct
    out.write("\r[%s%s] %3d%% %d/%d bytes" % ("#" * n, "." * (width - n), 100 * sent // max(total, 1), sent, total))
    if sent >= total:
        out.write("\n")
    out.flush()


def sha256_file(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for b in iter(lambda: f.read(65536), b""):
            h.update(b)
    return h.hexdigest()


def tree_version(lib):
    # VERSION in the package's __init__.py, read without importing it.
    with open(os.path.join(lib, "esp32motor", "__init__.py")) as f:
        m = re.search(r"^VERSION\s*=\s*[\"']([^\"']+)", f.read(), re.M)
    if m:
        return m.group(1)
    raise SystemExit("ota: no VERSION in %s/esp32motor/__init__.py" % lib)


def bundle_parts(lib, mpy):
    # -> [(bundle path, local file)]: the package's modules, compiled with
    # the deploy tool's pinned mpy-cross for a MicroPython board (mpy: its
    # .mpy major version), as sources for one that runs CPython (None).
    out = os.path.join(frozen.BUILD, "ota", hashlib.sha1(os.path.abspath(lib).encode()).hexdigest()[:12])
    parts = []
    for rel, (src, compiled) in sorted(deploy.package_sources(lib).items()):
        if not compiled:
            parts.append((rel, src))
        elif mpy is None:
            parts.append((rel[:-4] + ".py", src))
        else:
            dst = os.path.join(out, rel)
            deploy._compile(src, dst, rel[:-4] + ".py")
            parts.append((rel, dst))
    return parts


def make_bundle(key, lib, mpy, motor_mode, force=False):
    # -> (head bytes, [(local file, size)], payload size, version)
    version = tree_version(lib)
    if mpy is not None:
        have = deploy.mpy_cross_version()[0]
        if have != mpy:
            raise SystemExit("ota: the board loads .mpy v%d, this mpy-cross writes v%d" % (mpy, have))
    entries, parts = [], []
    for rel, local in bundle_parts(lib, mpy):
        size = os.path.getsize(local)
        entries.append(("file", size, sha256_file(local), rel))
        parts.append((local, size))
    meta = {"kind": "bundle", "version": version, "motor_mode": motor_mode, "mpy": "none" if mpy is None else mpy}
    if force:
        meta["force"] = "yes"
    return build(key.encode(), meta, entries), parts, version


def make_firmware(key, image, lib, motor_mode, force=False):
    # An app image (the build's micropython.bin): ESP32 image magic, then
    # the app descriptor's magic word 32 bytes in. firmware.bin would be the
    # bootloader and partition table too, which an app partition cannot take.
    with open(image, "rb") as f:
        head = f.read(36)
    if len(head) < 36 or head[0] != 0xE9 or head[32:36] != (0xABCD5432).to_bytes(4, "little"):
        raise SystemExit("ota: %s is not an ESP32 app image (give the build's micropython.bin, "
                         "not firmware.bin)" % image)
    version = tree_version(lib)
    size = os.path.getsize(image)
    meta = {"kind": "firmware", "version": version, "motor_mode": motor_mode}
    if force:
        meta["force"] = "yes"
    return build(key.encode(), meta, [("image", size, sha256_file(image))]), [(image, size)], version


def wait_healthy(board, version, seconds, say):
    # The board reboots, boots the update on probation and confirms it once
    # serving (or rolls back). -> (ok, last status)
    end = time.time() + seconds
    time.sleep(1)
    s = None
    while time.time() < end:
        try:
            code, s = board.get("/ota")
        except (OSError, http.client.HTTPException, ValueError):
            time.sleep(0.5)
            continue
        if code == 200 and not s.get("probation"):
            result = s.get("last_result") or ""
            if "rolled back" in result:
                return False, s
            if s.get("version") == version or result.startswith("ok"):
                return True, s
        time.sleep(0.5)
    return False, s


def main(argv=None):
    args = parse_args(argv)
    board = Board(args.host, args.token)
    kind = "firmware" if args.firmware else "bundle"
    try:
        code, info = board.get("/ota")
    except (OSError, http.client.HTTPException, ValueError) as e:
        if not args.dry_run:
            raise SystemExit("ota: no answer from %s (%s)" % (args.host, e))
        code, info = 0, None
    if code == 401:
        raise SystemExit("ota: the board wants its API token (--token)")
    if code not in (0, 200):
        raise SystemExit("ota: GET /ota answered %d: %s" % (code, info))
    if info is None:
        print("# dry run: %s did not answer; assuming a MicroPython board (.mpy v6)" % args.host)
        info = {"mpy": 6, "motor_mode": None, "version": "?"}
    mode = deploy.MODES[args.motors] if args.motors else None
    if mode is None and args.firmware:
        name = os.path.basename(args.firmware)
        mode = "two_motor" if "two" in name else "four_motor" if "four" in name else None
        if mode is None:
            raise SystemExit("ota: say which motor mode the image is built for (--motors four|two)")
    mode = mode or info.get("motor_mode") or "four_motor"
    if args.firmware:
        head, parts, version = make_firmware(args.key, args.firmware, args.lib, mode, args.force)
    else:
        head, parts, version = make_bundle(args.key, args.lib, info.get("mpy"), mode, args.force)
    total = len(head) + sum(n for _, n in parts)
    path = "/ota/" + kind
    print("# board: version %s, %s; sending %s %s for %s (%d bytes, %d file%s)" % (
        info.get("version"), info.get("motor_mode"), kind, version, mode, total, len(parts),
        "" if len(parts) == 1 else "s"))
    if args.dry_run:
        print("# POST http://%s:%d%s" % (board.host, board.port, path))
        for line in head.decode().splitlines()[1:]:
            print("  " + (line[:4] + "<hmac-sha256>" if line.startswith("sig ") else line))
        print("# dry run: nothing was sent")
        return 0
    code, r = board.post(path, head, parts, total, bar)
    if code != 200:
        print("ota: refused (%d): %s" % (code, (r or {}).get("error", r)), file=sys.stderr)
        return 1
    print("# installed %s %s; the board reboots into it on probation" % (kind, version))
    ok, s = wait_healthy(board, version, args.wait, print)
    if not ok:
        print("ota: the board did not come back healthy: %s" % ((s or {}).get("last_result") or "no answer"),
              file=sys.stderr)
        return 1
    print("# done: the board runs %s (healthy)" % s.get("version"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
