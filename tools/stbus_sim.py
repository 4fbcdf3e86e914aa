#!/usr/bin/env python3
# Virtual ST3215 bus on a pty: real Feetech tools (the official SDK,
# feetech-cli, LeRobot) and the firmware's own driver talk to it as to a USB
# bus-servo adapter with servos attached. Runs until killed.
#
#   tools/stbus_sim.py --link ./stbus --ids 1,2,3 [--echo] [--fault-rate 0.1] [--record bytes.bin]
import argparse
import os
import select
import signal
import sys
import time
import tty

from simulator.stbus_model import VirtualBus  # tools/ is this script's folder, first on the path


def _ids(text):
    ids = tuple(int(x) for x in text.split(",") if x.strip())
    for i in ids:
        if not 0 <= i <= 253:
            raise argparse.ArgumentTypeError("ids are 0..253")
    return ids


def _rate(text):
    r = float(text)
    if not 0.0 <= r <= 1.0:
        raise argparse.ArgumentTypeError("fault rate is 0..1")
    return r


def parse_args(argv=None):
    p = argparse.ArgumentParser(description="Virtual ST3215 servos behind a pty.")
    p.add_argument("--link", required=True, help="symlink to create at this path, pointing at the pty")
    p.add_argument("--ids", type=_ids, default=(1, 2, 3), help="servo ids, comma separated (default 1,2,3)")
    p.add_argument("--echo", action="store_true", help="echo every byte sent, as one-wire half-duplex wiring does")
    p.add_argument("--fault-rate", type=_rate, default=0.0, help="fraction of replies dropped or corrupted")
    p.add_argument("--seed", type=int, default=1, help="seed of the fault pattern")
    p.add_argument("--record", default=None, help="append every byte the bus receives to this file (raw)")
    return p.parse_args(argv)


def serve(master, bus, echo, stop, record=None):
    while not stop():
        r, _, _ = select.select([master], [], [], 0.2)
        if not r:
            continue
        try:
            data = os.read(master, 4096)
        except OSError:  # no client has the pty open right now
            time.sleep(0.05)
            continue
        if record is not None:
            record.write(data)
            record.flush()
        out = (data if echo else b"") + bus.feed(data)
        if out:
            os.write(master, out)


def main(argv=None):
    args = parse_args(argv)
    master, slave = os.openpty()
    tty.setraw(slave)  # bytes pass untouched: no echo, no CR/LF mapping
    path = os.ttyname(slave)
    link = args.link
    if os.path.islink(link):
        os.unlink(link)
    os.symlink(path, link)
    done = []
    signal.signal(signal.SIGTERM, lambda *a: done.append(1))
    bus = VirtualBus(args.ids, fault_rate=args.fault_rate, seed=args.seed)
    print(path, flush=True)
    print("stbus_sim: servos %s on %s (%s)%s%s" % (
        ",".join(str(i) for i in args.ids), link, path, ", echo" if args.echo else "",
        ", fault rate %g" % args.fault_rate if args.fault_rate else ""), file=sys.stderr, flush=True)
    record = open(args.record, "ab") if args.record else None
    try:
        serve(master, bus, args.echo, lambda: bool(done), record)
    except KeyboardInterrupt:
        pass
    finally:
        if record is not None:
            record.close()
        try:
            if os.readlink(link) == path:
                os.unlink(link)
        except OSError:
            pass
        os.close(slave)  # keeps the pty alive while no client has it open
        os.close(master)
    return 0


if __name__ == "__main__":
    sys.exit(main())
