#!/usr/bin/env python3
# Deploy the firmware onto a board running stock MicroPython, over mpremote:
# ask the board what it runs, compile the package and the pinned microdot with
# the matching mpy-cross, copy what changed to /lib, install the aioble parts
# and ssd1306 with mip, copy boot.py and main.py, write the board configuration
# (and WiFi credentials) into the settings store, reset. Re-running is harmless.
import argparse
import hashlib
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile

_HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(_HERE)
sys.path.insert(0, _HERE)
sys.path.insert(0, os.path.join(ROOT, "lib"))

import frozen  # noqa: E402
from esp32motor import VERSION  # noqa: E402
from esp32motor.commands import Commands  # noqa: E402
from esp32motor.errors import CommandError  # noqa: E402
from esp32motor.settings.text import SECRETS, from_text  # noqa: E402

# What stock MicroPython lacks, installed with mip from micropython-lib: the
# aioble roles in use and the OLED driver, at the releases MicroPython v1.28.0's
# own micropython-lib holds (what a frozen image gets), with the files each
# puts in /lib (to tell whether it is there). manifest.py requires the same.
MIP_PACKAGES = {
    "aioble-peripheral": ("0.2.1", ("aioble/__init__.mpy", "aioble/core.mpy", "aioble/device.mpy",
                                    "aioble/peripheral.mpy")),
    "aioble-server": ("0.4.1", ("aioble/server.mpy",)),
    "ssd1306": ("0.1.0", ("ssd1306.mpy",)),
}
# The microdot modules the HTTP API uses; manifest.py freezes the same ones.
MICRODOT_FILES = ("__init__.py", "microdot.py", "helpers.py", "websocket.py")
PACKAGE = "esp32motor"
# Folders under /lib that this tool owns: files there that it did not put
# are removed (a stale .py would shadow the new .mpy).
OWNED = (PACKAGE, "microdot")
MIN_VERSION = (1, 28, 0)
MODES = {"four": "four_motor", "two": "two_motor"}
_PROBE_MARK = "DEPLOY-PROBE"
_SETTINGS_MARK = "DEPLOY-SETTINGS"
_PROBE_SHOWN = "<probe: version, mpy ABI, file hashes, stored motor mode>"

# Runs on the board (raw REPL): version, mpy ABI, a sha256 of every file
# under /lib and of boot.py/main.py, and the motor mode settings.json holds
# (that one key: nothing else of the settings is read out, no secret).
PROBE = """\
import sys, os, json, hashlib, binascii
def _h(p):
    d = hashlib.sha256()
    with open(p, 'rb') as f:
        while True:
            b = f.read(512)
            if not b:
                break
            d.update(b)
    return binascii.hexlify(d.digest()).decode()
_f = {}
_d = []
def _w(p):
    try:
        it = list(os.ilistdir(p))
    except OSError:
        return
    _d.append(p)
    for e in it:
        q = p + '/' + e[0]
        if e[1] & 0x4000:
            _w(q)
        else:
            _f[q] = _h(q)
_w(%(lib)r)
for _p in (%(root)r + 'boot.py', %(root)r + 'main.py'):
    try:
        _f[_p] = _h(_p)
    except OSError:
        pass
_m = None
try:
    with open(%(root)r + 'settings.json') as _s:
        _m = json.load(_s).get('motor_mode')
except Exception:
    pass
print(%(mark)r, json.dumps({'name': sys.implementation.name, 'version': list(sys.implementation.version[:3]),
    'mpy': getattr(sys.implementation, '_mpy', 0), 'platform': sys.platform, 'files': _f, 'dirs': _d,
    'motor_mode': _m if _m in ('four_motor', 'two_motor') else None}))
"""

# Runs on the board after the copy: the package's own settings store, so the
# JSON layout, validation and atomic write are the firmware's. Keeps every
# other stored setting (WiFi credentials included) as it was.
SETTINGS_SCRIPT = """\
import json, sys
if %(lib)r not in sys.path:
    sys.path.append(%(lib)r)  # the unix port's path lacks it
from esp32motor.settings import Settings
Settings(%(root)r).update(json.loads(%(values)r))
from esp32motor.ota import appslot
appslot.forget(%(root)r)  # the app just copied runs, not one installed over the air
import esp32motor
print(%(mark)r, 'ok', esp32motor.VERSION)
"""


class Refused(Exception):
    pass


def parse_args(argv=None):
    p = argparse.ArgumentParser(description="Deploy the firmware onto a board running stock MicroPython v1.28.")
    p.add_argument("--port", help="serial port of the board (default: mpremote's auto)")
    p.add_argument("--motors", choices=sorted(MODES),
                   help="store the board's motor configuration (default: keep the stored one; a new board "
                        "boots four_motor)")
    p.add_argument("--wifi", nargs=2, metavar=("SSID", "PASSWORD"), help="store WiFi credentials")
    p.add_argument("--radio", choices=("ble", "wifi"), help="store the boot radio mode (default: leave it)")
    p.add_argument("--ota-key", metavar="KEY", help="store the key that signs updates over WiFi (tools/ota.py)")
    p.add_argument("--board", metavar="FILE",
                   help="JSON object of pin/address overrides for the settings key 'board' (see esp32motor/board/)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="store a setting, checked as the console's `set` checks it (repeatable; e.g. mqtt_host=...)")
    p.add_argument("--dry-run", action="store_true",
                   help="print every mpremote command, change nothing (asks the board only with --port)")
    p.add_argument("--force", action="store_true", help="copy and install everything, changed or not")
    p.add_argument("--no-mip", action="store_true", help="skip the mip install (no internet; parts already there)")
    p.add_argument("--unix-root", metavar="DIR",
                   help="target a MicroPython unix port REPL whose files live under DIR: no resets, any platform")
    p.add_argument("--mpremote", default=os.environ.get("MPREMOTE"),
                   help="mpremote command (default: the one installed with this Python, as `python -m mpremote`)")
    p.add_argument("--write-package-json", action="store_true", help="regenerate package.json (for mip) and exit")
    return p.parse_args(argv)


def settings_values(args):
    # The settings the board gets, checked by the command layer's own rules
    # (Commands.set_wifi, the settings schema) before the board is touched.
    values = {"motor_mode": MODES[args.motors]} if args.motors else {}
    if args.board:
        from esp32motor.board import BoardConfig

        try:
            with open(args.board) as f:
                overrides = json.load(f)
            if not isinstance(overrides, dict):
                raise ValueError("it must hold a JSON object")
            # the firmware's own checks (against the default mode when --motors is not given)
            BoardConfig(values.get("motor_mode", MODES["four"]), **dict(overrides))
        except (OSError, ValueError, TypeError) as e:
            raise CommandError("--board %s: %s" % (args.board, e))
        values["board"] = overrides
    if args.radio:
        values["radio_mode"] = args.radio
    if args.ota_key is not None:
        values["ota_key"] = args.ota_key
    if args.wifi:
        got = {}

        class _Store:
            def update(self, v):
                got.update(v)

        class _Cmd:
            settings = _Store()
            console_busy = False
            log = staticmethod(lambda line: None)
            flash = staticmethod(lambda text: None)

        Commands.set_wifi(_Cmd(), args.wifi[0], args.wifi[1])
        values.update(got)
    for name in ("motor_mode", "radio_mode", "ota_key"):
        if name in values:
            from_text(name, values[name])
    for item in args.set:
        name, eq, text = item.partition("=")
        if not eq:
            raise CommandError("--set takes NAME=VALUE, got %r" % item)
        if name in ("wifi_ssid", "wifi_password", "radio_mode", "motor_mode", "board", "ota_key"):
            raise CommandError("--set %s: it has its own option (--wifi, --radio, --motors, --board, --ota-key)" % name)
        values[name] = from_text(name, text)
    return values


def masked(values):
    return " ".join("%s=%s" % (k, "********" if k in SECRETS and values[k] else json.dumps(values[k]))
                    for k in sorted(values))


# --- compiling --------------------------------------------------------------
def _mpy_cross():
    # The pinned mpy-cross (requirements-test.txt) of this interpreter.
    try:
        import mpy_cross
    except ImportError:
        raise SystemExit("deploy: no mpy-cross here; run it as .venv/bin/python tools/deploy.py (make venv)")

    mpy_cross.fix_perms()
    return mpy_cross.mpy_cross


def mpy_cross_version():
    out = subprocess.run([_mpy_cross(), "--version"], capture_output=True, text=True, check=True)
    m = re.search(r"mpy v(\d+)\.(\d+)", out.stdout)
    if not m:
        raise SystemExit("mpy-cross printed no mpy version: %r" % out.stdout)
    return int(m.group(1)), int(m.group(2))


def _compile(src, dst, name, force=False):
    # Compiled again when the source's content is not what the output was
    # made from (its sha256 beside it) or with --force. Modification times
    # do not decide: a checkout, `cp -p` or an editor can leave an edit older.
    digest = sha256(src)
    made_from = dst + ".src-sha256"
    if not force and os.path.exists(dst) and frozen._read(made_from) == digest:
        return False
    # Compiled aside and renamed: another deploy or OTA bundle (parallel
    # tests) may read dst meanwhile.
    os.makedirs(os.path.dirname(dst), exist_ok=True)
    part = "%s.%d" % (dst, os.getpid())
    subprocess.run([_mpy_cross(), "-s", name, "-o", part, src], check=True)
    os.replace(part, dst)
    with open(part, "w") as f:
        f.write(digest)
    os.replace(part, made_from)
    return True


def package_sources(lib=None):
    # -> {path under /lib: (source, compile?)}: every module of the package
    # and its data files (the controller page). tools/ota.py bundles these.
    files = {}
    lib = lib or os.path.join(ROOT, "lib")
    for folder, dirs, names in os.walk(os.path.join(lib, PACKAGE)):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for n in sorted(names):
            src = os.path.join(folder, n)
            rel = os.path.relpath(src, lib).replace(os.sep, "/")
            if n.endswith(".py"):
                files[rel[:-3] + ".mpy"] = (src, True)
            elif not n.endswith((".pyc", ".pyi")):
                files[rel] = (src, False)  # data, served as it is
    return files


def package_files():
    # -> {path under /lib: (source, compile?)}: the package, and the pinned
    # microdot modules.
    files = package_sources()
    md = os.path.join(frozen.fetch_microdot(log=lambda line: print(line, file=sys.stderr)), "microdot")
    for n in MICRODOT_FILES:
        files["microdot/" + n[:-3] + ".mpy"] = (os.path.join(md, n), True)
    return files


def build_files(out, force=False):
    # -> {path under /lib: local file to copy}, compiled into `out`.
    files = {}
    for rel, (src, compiled) in package_files().items():
        if compiled:
            dst = os.path.join(out, rel)
            _compile(src, dst, rel[:-4] + ".py", force)
            files[rel] = dst
        else:
            files[rel] = src
    prune(out, files.values())
    return files


def prune(out, keep):
    # The .mpy files (and their source digests) under `out` that are not in
    # `keep` go: a module moved or renamed since the last build leaves no
    # stale .mpy in the build tree, which is what the board gets. The digests
    # of kept files and the MPY_CROSS stamp stay (staleness is by content).
    keep = set(keep)
    for folder, dirs, names in os.walk(out):
        for n in names:
            path = os.path.join(folder, n)
            made = path[:-len(".src-sha256")] if n.endswith(".src-sha256") else path
            if made.endswith(".mpy") and made not in keep:
                os.remove(path)


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


# --- package.json, for `mpremote mip install --target / github:OWNER/REPO` ---
_MICRODOT_URL = "https://raw.githubusercontent.com/miguelgrinberg/microdot/v%s/src/microdot/%s"


def _tracked_files(folder):
    # The files git holds (what a clone, and so mip, gets), else the folder's.
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--", folder], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
        names = [n for n in out.split("\0") if n]
    except (OSError, subprocess.CalledProcessError):
        names = []
    if not names:
        for d, dirs, files in os.walk(os.path.join(ROOT, folder)):
            names += [os.path.relpath(os.path.join(d, n), ROOT).replace(os.sep, "/") for n in files]
    return sorted(n for n in names if "__pycache__" not in n and not n.endswith((".pyc", ".pyi")))


def package_json():
    # mip copies sources as they are: the package (paths from the board's
    # root), boot.py and main.py; microdot at its pinned tag; micropython-lib
    # parts from the index. Regenerate with `make package-json`.
    import esp32motor

    urls = [[n, n] for n in _tracked_files("lib/" + PACKAGE)]
    version = frozen.microdot_version()
    for n in MICRODOT_FILES:
        urls.append(["lib/microdot/" + n, _MICRODOT_URL % (version, n)])
    urls += [["boot.py", "boot.py"], ["main.py", "main.py"]]
    deps = [[name, MIP_PACKAGES[name][0]] for name in sorted(MIP_PACKAGES)]
    return {"urls": urls, "deps": deps, "version": esp32motor.VERSION}


def package_json_text():
    # One pair a line, so a new module is a one-line diff.
    d = package_json()
    pairs = lambda rows: ",\n".join("    " + json.dumps(r) for r in rows)  # noqa: E731
    return '{\n  "urls": [\n%s\n  ],\n  "deps": [\n%s\n  ],\n  "version": %s\n}\n' % (
        pairs(d["urls"]), pairs(d["deps"]), json.dumps(d["version"]))


# --- the board --------------------------------------------------------------
def mpremote_command(given):
    # The mpremote of this interpreter (the venv's, pinned), run as a module
    # so an unactivated venv works; else one on PATH; else say what to do.
    if given:
        return shlex.split(given)
    try:
        import mpremote  # noqa: F401
    except ImportError:
        found = shutil.which("mpremote")
        if found:
            return [found]
        raise SystemExit("deploy: mpremote is not installed: run `make venv` and use .venv/bin/python "
                         "tools/deploy.py (or `pip install mpremote==1.28.0`)")
    return [sys.executable, "-m", "mpremote"]


class Mpremote:
    def __init__(self, args, root):
        self.cmd = mpremote_command(args.mpremote)
        self.own = not args.mpremote  # this interpreter's module
        self.connect = ["connect", args.port] if args.port else []
        if args.unix_root:
            self.connect.append("resume")  # a soft reset would end the unix port
        self.dry = args.dry_run
        self.root = root

    def argv(self, words):
        return self.cmd + self.connect + list(words)

    def show(self, words):
        # Our interpreter relative to here when it is the venv's, so the line
        # can be copied and run again.
        cmd = self.argv(words)
        if self.own and cmd[0].startswith(os.getcwd() + os.sep):
            cmd = [os.path.relpath(cmd[0])] + cmd[1:]
        print("$ " + shlex.join(cmd), flush=True)

    def run(self, words, capture=False, read_only=False, shown=None):
        self.show(shown or words)
        if self.dry and not read_only:
            return ""
        r = subprocess.run(self.argv(words), capture_output=capture, text=True)
        if r.returncode != 0:
            if capture:
                sys.stderr.write(r.stdout + r.stderr)
            raise SystemExit("mpremote failed (exit %d)" % r.returncode)
        return r.stdout if capture else ""


def probe(mp):
    code = PROBE % {"lib": mp.root + "lib", "root": mp.root, "mark": _PROBE_MARK}
    out = mp.run(["exec", code], capture=True, read_only=True, shown=["exec", _PROBE_SHOWN])
    for line in out.splitlines():
        if line.startswith(_PROBE_MARK + " "):
            return json.loads(line[len(_PROBE_MARK) + 1:])
    raise SystemExit("the board did not answer the probe:\n" + out)


def check_board(info, mpy_version, unix):
    name = info.get("name")
    version = tuple(info.get("version") or ())
    if name != "micropython":
        raise Refused("the board runs %s, not MicroPython" % name)
    if version < MIN_VERSION:
        raise Refused("the board runs MicroPython %s; this firmware needs v%s or newer: flash a current "
                      "MicroPython first (README)" % (".".join(map(str, version)), ".".join(map(str, MIN_VERSION))))
    abi = info.get("mpy", 0) & 0xFF
    if abi != mpy_version[0]:
        raise Refused("the board loads .mpy v%d, mpy-cross makes v%d.%d" % (abi, mpy_version[0], mpy_version[1]))
    if info.get("platform") != "esp32" and not unix:
        raise Refused("the board is %s, not an esp32" % info.get("platform"))


def fresh_board():
    # What --dry-run assumes without a port: stock v1.28.0, nothing deployed.
    return {"name": "micropython", "version": list(MIN_VERSION), "mpy": 6, "platform": "esp32",
            "files": {}, "dirs": []}


def copy_plan(files, info, root, force):
    # -> mpremote words for one chained invocation (empty: all up to date).
    have = info.get("files", {})
    dirs = set(info.get("dirs", ()))
    lib = root + "lib"
    want = {lib + "/" + rel: local for rel, local in files.items()}
    for name in ("boot.py", "main.py"):
        want[root + name] = os.path.join(ROOT, name)
    steps = []
    for d in sorted({lib} | {p.rsplit("/", 1)[0] for p in want if p.startswith(lib + "/")}):
        if d not in dirs:
            # parents first: sorted() puts /lib before /lib/esp32motor
            steps.append(["fs", "mkdir", ":" + d])
    for remote in sorted(want):
        if force or have.get(remote) != sha256(want[remote]):
            steps.append(["fs", "cp", "-f", os.path.relpath(want[remote]), ":" + remote])
    for remote in sorted(have):
        owned = any(remote.startswith("%s/%s/" % (lib, o)) for o in OWNED)
        if owned and remote not in want:
            steps.append(["fs", "rm", ":" + remote])
    words = []
    for s in steps:
        words += (["+"] if words else []) + s
    return words, len(steps)


def missing_mip(info, root, force):
    have = info.get("files", {})
    return ["%s@%s" % (p, MIP_PACKAGES[p][0]) for p in sorted(MIP_PACKAGES)
            if force or any(root + "lib/" + n not in have for n in MIP_PACKAGES[p][1])]


def motor_mode_plan(args, info):
    # What the board will run and why: only --motors changes a stored mode.
    stored = info.get("motor_mode")
    if args.motors:
        new = MODES[args.motors]
        was = " (the board stores %s)" % stored if stored and stored != new else ""
        return "%s, written (--motors %s)%s" % (new, args.motors, was)
    if stored:
        return "%s, kept: the board stores it and --motors was not given" % stored
    return "four_motor, the firmware's default: the board stores none and --motors was not given"


def deploy(args):
    root = os.path.abspath(args.unix_root).rstrip("/") + "/" if args.unix_root else "/"
    values = settings_values(args)
    mpy_version = mpy_cross_version()
    mp = Mpremote(args, root)
    print("# deploying esp32motor %s" % VERSION)
    if args.dry_run and not args.port:
        print("# dry run without --port: a stock MicroPython v%s board with nothing deployed"
              % ".".join(map(str, MIN_VERSION)))
        mp.show(["exec", _PROBE_SHOWN])
        info = fresh_board()
    else:
        info = probe(mp)
    check_board(info, mpy_version, bool(args.unix_root))
    print("# board: MicroPython %s, mpy v%d, %s" % (".".join(map(str, info["version"])), info["mpy"] & 0xFF,
                                                    info["platform"]))

    out = os.path.join(frozen.BUILD, "deploy")
    stamp = os.path.join(out, "MPY_CROSS")
    version = "%d.%d" % mpy_version
    if frozen._read(stamp) != version:
        shutil.rmtree(out, ignore_errors=True)
        os.makedirs(out)
        with open(stamp, "w") as f:
            f.write(version)
    files = build_files(out, args.force)
    words, n = copy_plan(files, info, root, args.force)
    if words:
        print("# files: %d changes" % n)
        mp.run(words)
    else:
        print("# files: all %d up to date" % (len(files) + 2))

    if args.no_mip:
        print("# mip: skipped (--no-mip)")
    else:
        pkgs = missing_mip(info, root, args.force)
        if pkgs:
            mp.run(["mip", "install", "--target", root + "lib"] + pkgs)
        else:
            print("# mip: %s already installed" % ", ".join(sorted(MIP_PACKAGES)))

    print("# motor mode: " + motor_mode_plan(args, info))
    print("# settings: " + (masked(values) or "none to write"))
    script = SETTINGS_SCRIPT % {"root": root, "lib": root + "lib", "values": json.dumps(values),
                                "mark": _SETTINGS_MARK}
    if args.dry_run:
        mp.show(["run", "<settings script>"])
    else:
        # A private temporary file, so the password is never on a command line.
        fd, path = tempfile.mkstemp(prefix="esp32motor-settings-", suffix=".py")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(script)
            out = mp.run(["run", path], capture=True, shown=["run", "<settings script>"])
        finally:
            os.unlink(path)
        if _SETTINGS_MARK + " ok" not in out:
            raise SystemExit("writing the settings failed:\n" + out)
        got = out.split(_SETTINGS_MARK + " ok", 1)[1].split()
        print("# the board holds esp32motor %s" % (got[0] if got else "?"))

    if args.unix_root:
        print("# reset: skipped (unix port)")
    else:
        mp.run(["reset"])
    print("# done" if not args.dry_run else "# dry run: nothing was changed")


def main(argv=None):
    args = parse_args(argv)
    if args.write_package_json:
        with open(os.path.join(ROOT, "package.json"), "w") as f:
            f.write(package_json_text())
        return
    try:
        deploy(args)
    except CommandError as e:
        raise SystemExit("deploy: %s" % e)
    except Refused as e:
        raise SystemExit("deploy refused: %s" % e)


if __name__ == "__main__":
    main()
