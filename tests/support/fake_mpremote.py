#!/usr/bin/env python3
# A stand-in for the mpremote command line with a board behind it, for
# tests/test_deploy.py: the same words (connect PORT [resume], fs mkdir/cp/rm,
# exec, run, mip install --target, reset, chained with "+"), a board made of
# a folder (FAKE_BOARD/fs is its root) and board.json (what sys.implementation
# says). Every call is appended to FAKE_BOARD/log.jsonl. Errors follow
# mpremote's: mkdir of an existing folder, cp into a missing one, rm of a
# missing file all fail with exit status 1.
import hashlib
import json
import os
import sys

BOARD = os.environ["FAKE_BOARD"]
FS = os.path.join(BOARD, "fs")
LIB = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "lib")

# What micropython-lib's index installs for each package (dependencies included).
MIP = {
    "aioble-core": ("aioble/__init__.mpy", "aioble/core.mpy", "aioble/device.mpy"),
    "aioble-peripheral": ("aioble/peripheral.mpy",),
    "aioble-server": ("aioble/server.mpy",),
    "ssd1306": ("ssd1306.mpy",),
}
MIP_DEPS = {"aioble-peripheral": ("aioble-core",), "aioble-server": ("aioble-core",)}


def local(remote):
    remote = remote[1:] if remote.startswith(":") else remote
    return os.path.join(FS, remote.lstrip("/"))


def fail(msg):
    print(msg)
    sys.exit(1)


def probe():
    info = json.load(open(os.path.join(BOARD, "board.json")))
    files, dirs = {}, []
    for folder, subdirs, names in os.walk(os.path.join(FS, "lib")):
        dirs.append("/" + os.path.relpath(folder, FS))
        for n in names:
            p = os.path.join(folder, n)
            files["/" + os.path.relpath(p, FS)] = hashlib.sha256(open(p, "rb").read()).hexdigest()
    for n in ("boot.py", "main.py"):
        p = os.path.join(FS, n)
        if os.path.exists(p):
            files["/" + n] = hashlib.sha256(open(p, "rb").read()).hexdigest()
    mode = None  # the real probe reads this one key of the settings
    try:
        mode = json.load(open(os.path.join(FS, "settings.json"))).get("motor_mode")
    except (OSError, ValueError):
        pass
    info.update(files=files, dirs=dirs, motor_mode=mode if mode in ("four_motor", "two_motor") else None)
    print("DEPLOY-PROBE " + json.dumps(info))


def run_script(code):
    # The settings script, run for real on the board's folder with the
    # firmware's own settings module.
    sys.path.insert(0, LIB)
    code = code.replace("Settings('/')", "Settings(%r)" % FS)
    exec(compile(code, "<board>", "exec"), {})


def mip(words):
    target = words[words.index("--target") + 1]
    pkgs = [w for w in words[1:] if w != "--target" and w != target]
    todo = []
    for p in pkgs:
        p = p.split("@")[0]  # name@version: the index's versioned package
        todo += list(MIP_DEPS.get(p, ())) + [p]
    for p in todo:
        for f in MIP[p]:
            dst = os.path.join(local(target), f)
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            with open(dst, "wb") as fh:
                fh.write(b"M\x06mip " + p.encode())


def command(words, record):
    if words[:2] == ["fs", "mkdir"]:
        if os.path.exists(local(words[2])):
            fail("mkdir: File exists")
        os.mkdir(local(words[2]))
    elif words[:2] == ["fs", "cp"]:
        src, dst = [w for w in words[2:] if not w.startswith("-")]
        if not os.path.isdir(os.path.dirname(local(dst))):
            fail("cp: No such file or directory")
        with open(src, "rb") as f, open(local(dst), "wb") as g:
            g.write(f.read())
    elif words[:2] == ["fs", "rm"]:
        if not os.path.isfile(local(words[2])):
            fail("rm: No such file or directory")
        os.remove(local(words[2]))
    elif words[0] == "exec":
        if "DEPLOY-PROBE" not in words[1]:
            fail("fake mpremote: unknown exec")
        probe()
    elif words[0] == "run":
        code = open(words[1]).read()
        record["script"] = code
        run_script(code)
    elif words[0] == "mip" and words[1] == "install":
        mip(words[1:])
    elif words == ["reset"]:
        pass
    else:
        fail("fake mpremote: unknown command %r" % words)


def main(argv):
    record = {"argv": argv}
    try:
        words = list(argv)
        if words[:1] == ["connect"]:
            record["port"] = words[1]
            words = words[2:]
        if words[:1] == ["resume"]:
            words = words[1:]
        cmd = []
        for w in words + ["+"]:
            if w == "+":
                command(cmd, record)
                cmd = []
            else:
                cmd.append(w)
    finally:
        with open(os.path.join(BOARD, "log.jsonl"), "a") as f:
            f.write(json.dumps(record) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
