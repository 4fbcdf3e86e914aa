#!/usr/bin/env python3
# `make firmware`'s check of MPY_DIR, before anything is built: shows the
# folder it was given and the MicroPython version that folder holds, and
# refuses anything but a v1.28 checkout with its micropython-lib submodule.
import os
import re
import sys

WANT = (1, 28)


def version(mpy_dir):
    # -> (major, minor, micro) from py/mpconfig.h, or None.
    try:
        with open(os.path.join(mpy_dir, "py", "mpconfig.h")) as f:
            text = f.read()
    except OSError:
        return None
    parts = [re.search(r"#define MICROPY_VERSION_%s \((\d+)\)" % k, text) for k in ("MAJOR", "MINOR", "MICRO")]
    return tuple(int(m.group(1)) for m in parts) if all(parts) else None


def check(mpy_dir, board_dir):
    # -> the lines to print and an exit status.
    shown = mpy_dir or "(empty)"
    lines = ["MPY_DIR = %s" % shown]
    if not mpy_dir:
        return lines + ["MPY_DIR is not set: make firmware BOARD=four MPY_DIR=~/micropython"], 2
    path = os.path.abspath(os.path.expanduser(mpy_dir))
    if path != mpy_dir:
        lines[0] += " (%s)" % path
    v = version(path)
    if v is None or not os.path.isfile(os.path.join(path, "ports", "esp32", "Makefile")):
        return lines + ["%s is not a MicroPython checkout (no py/mpconfig.h or ports/esp32): "
                        "git clone -b v1.28.0 https://github.com/micropython/micropython.git" % path], 2
    text = "v%d.%d.%d" % v
    lines.append("MicroPython checkout: %s" % text)
    if v[:2] != WANT:
        return lines + ["this firmware needs MicroPython v1.28 (v1.28.0), the checkout is %s: "
                        "git -C %s checkout v1.28.0" % (text, path)], 2
    if not os.path.isfile(os.path.join(path, "lib", "micropython-lib", "README.md")):
        return lines + ["micropython-lib missing: make -C %s/ports/esp32 BOARD_DIR=%s submodules"
                        % (path, board_dir)], 2
    return lines, 0


def main(argv):
    lines, rc = check(argv[1] if len(argv) > 1 else "", argv[2] if len(argv) > 2 else "")
    for line in lines:
        print(line)
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv))
