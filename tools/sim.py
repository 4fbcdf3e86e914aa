#!/usr/bin/env python3
# Host simulator: the firmware's own application (esp32motor.app) on the
# simulated board. Nothing here re-implements device behaviour.
import argparse
import os
import signal
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(_HERE), "lib"))
sys.path.insert(0, _HERE)

from esp32motor import app  # noqa: E402
from simboard import SimBoard  # noqa: E402
from simconsole import StdioConsole  # noqa: E402


def _ids(text):
    return tuple(int(x) for x in text.split(",") if x.strip())


def parse_args(argv=None):
    p = argparse.ArgumentParser(description="Run the firmware on a simulated board.")
    p.add_argument("--motors", choices=("four", "two"), default="four")
    p.add_argument("--state-dir", default=".sim", help="simulated flash (settings)")
    p.add_argument("--http-port", type=int, default=8080)
    p.add_argument("--radio", choices=("wifi", "ble"), default="wifi",
                   help="boot mode when the state dir holds none")
    p.add_argument("--wifi-fail", action="store_true", help="the station never gets an IP")
    p.add_argument("--servos", type=_ids, default=(1, 2, 3), help="ids of in-process virtual ST3215 servos")
    p.add_argument("--fault-rate", type=float, default=0.0,
                   help="fraction of the in-process servos' replies dropped or corrupted")
    p.add_argument("--stbus", default=None, help="pyserial port or URL of a real or virtual ST3215 bus")
    p.add_argument("--ble", default=None, help="Bumble HCI transport (default: in-process virtual controller)")
    p.add_argument("--battery-mv", type=int, default=11720)
    p.add_argument("--no-console", action="store_true", help="do not read commands from stdin")
    p.add_argument("--exit-at-eof", action="store_true", help="stop when stdin ends (scripts)")
    p.add_argument("--hold-boot", action="store_true", help="the BOOT button is held at reset: safe mode")
    p.add_argument("--leave-safe-mode", action="store_true", help="clear the crash count before booting")
    return p.parse_args(argv)


def make_board(args):
    os.makedirs(args.state_dir, exist_ok=True)
    board = SimBoard(
        args.state_dir,
        motor_mode=args.motors + "_motor",
        wifi_fail=args.wifi_fail,
        battery_mv=args.battery_mv,
        http_port=args.http_port,
        servos=args.servos,
        stbus=args.stbus,
    )
    board.ble_transport = args.ble
    board.st_fault_rate = args.fault_rate
    board.boot_held = args.hold_boot
    if args.leave_safe_mode:
        from esp32motor.safemode import Boot

        Boot(args.state_dir).leave()
    # Factory defaults of the simulated board: boot mode from --radio and a
    # station that has credentials, so `make sim` serves HTTP right away.
    board.factory_settings = {"radio_mode": args.radio, "wifi_ssid": "simulated"}
    return board


def _terminate(signum, frame):
    raise SystemExit(0)


def main(argv=None):
    args = parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    board = make_board(args)
    con = board.console_io = None if args.no_console else StdioConsole(exit_at_eof=args.exit_at_eof)
    # Commands piped in: stdout carries only their answers, the log goes to stderr.
    out = sys.stdout if con is None or con.interactive else sys.stderr
    try:
        app.run(board, log=lambda *a: print(*a, file=out, flush=True))
    except (KeyboardInterrupt, SystemExit):
        print("simulator stopped, motors off", file=out, flush=True)
    finally:
        if con is not None:
            con.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
