#!/usr/bin/env python3
# Host simulator: the firmware's own application (esp32motor.app) on the
# simulated board. Nothing here re-implements device behaviour.
import argparse
import asyncio
import os
import shlex
import signal
import socket
import sys

# The device package; the simulator's package (tools/simulator/) sits beside this file.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lib"))

from simulator.console import PtyConsole, StdioConsole  # noqa: E402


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
    p.add_argument("--stbus-timeout-ms", type=int, default=50,
                   help="how long the driver waits for a reply on the --stbus port (a slow adapter, a loaded host)")
    p.add_argument("--ble", default=None, help="Bumble HCI transport (default: in-process virtual controller)")
    p.add_argument("--battery-mv", type=int, default=11720)
    p.add_argument("--no-console", action="store_true", help="do not read commands from stdin")
    p.add_argument("--console-pty", metavar="LINK", default=None,
                   help="the console on a pty linked at LINK, as a board's USB serial port (a terminal program "
                        "types there; after `bridge usb` a servo tool opens it)")
    p.add_argument("--exit-at-eof", action="store_true", help="stop when stdin ends (scripts)")
    p.add_argument("--hold-boot", action="store_true", help="the BOOT button is held at reset: safe mode")
    p.add_argument("--leave-safe-mode", action="store_true", help="clear the crash count before booting")
    p.add_argument("--board", metavar="FILE|JSON",
                   help="pin/address overrides (BoardConfig names), a JSON file or text, stored as the setting 'board' "
                        "as tools/deploy.py --board does")
    p.add_argument("--st-echo", action=argparse.BooleanOptionalAction, default=None,
                   help="store the board option st_echo: the ST3215 bus hears its own bytes (one-wire wiring)")
    p.add_argument("--factory-reset", action="store_true",
                   help="start from factory state: erase the state dir's settings and boot record first")
    p.add_argument("--ws-idle-ms", type=int, default=None,
                   help="close an idle WebSocket after this many ms instead of 30 000 (tests; pinged at half)")
    p.add_argument("--runtime", choices=("cpython", "micropython"), default="cpython",
                   help="micropython: the same application under the pinned MicroPython unix port")
    p.add_argument("--lib", metavar="DIR", help="with --runtime micropython: run the package from DIR, e.g. "
                   "the lib/ of a tools/deploy.py --unix-root tree (its .mpy files), instead of lib/")
    return p.parse_args(argv)


def started_as(argv, drop=(), add=()):
    # The command that started this simulator, with flags dropped or added:
    # what to type to leave safe mode. `make sim` sets SIM_VIA.
    words = [w for w in argv if w not in drop] + [w for w in add if w not in argv or w in drop]
    if os.environ.get("SIM_VIA") == "make":
        return "make sim" + (" SIM_ARGS=" + shlex.quote(" ".join(words)) if words else "")
    py = sys.executable
    if py.startswith(os.getcwd() + os.sep):
        py = os.path.relpath(py)
    return shlex.join([py, sys.argv[0]] + words)


def port_in_use(host, port):
    # The reason the HTTP port cannot be had (as the server binds it), or None.
    s = socket.socket()
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((host, port))
    except OSError as e:
        return e.strerror or str(e)
    finally:
        s.close()
    return None


def store_board(args):
    # --board / --st-echo: what a deploy stores, checked by the firmware's
    # own BoardConfig, merged into the state dir's "board" setting.
    import json

    from esp32motor.board import BoardConfig
    from esp32motor.settings import Settings

    s = Settings(args.state_dir, log=lambda *a: None)
    new = dict(s.get("board") or {})
    try:
        if args.board is not None:
            text = args.board
            if not text.lstrip().startswith("{"):
                with open(text) as f:
                    text = f.read()
            got = json.loads(text)
            if not isinstance(got, dict):
                raise ValueError("it must hold a JSON object")
            new.update(got)
        if args.st_echo is not None:
            new["st_echo"] = args.st_echo
        BoardConfig(s.get("motor_mode") or args.motors + "_motor", **new)
    except (OSError, ValueError, TypeError) as e:
        raise SystemExit("sim: --board: %s" % e)
    s.update({"board": new})
    say("board options stored in %s: %s" % (os.path.join(args.state_dir, "settings.json"), json.dumps(new)))


def boot_mode(args):
    # The radio mode this start boots into: the state dir's, else --radio.
    from esp32motor.settings import Settings

    return Settings(args.state_dir, log=lambda *a: None, defaults={"radio_mode": args.radio}).get("radio_mode")


def prepare(args, argv):
    # What happens to the state dir before the app starts (on either
    # runtime), and the hints the safe-mode message shows
    # (simulator.start.make_board sets them on the board).
    os.makedirs(args.state_dir, exist_ok=True)
    args.leave_hint = started_as(argv, drop=("--hold-boot",), add=("--leave-safe-mode",))
    args.release_hint = started_as(argv, drop=("--hold-boot",))
    from esp32motor.safety import Boot

    if args.factory_reset:
        from esp32motor.commands.factory import reset
        from esp32motor.settings import Settings

        reset(Settings(args.state_dir), Boot(args.state_dir))
    if args.board is not None or args.st_echo is not None:
        store_board(args)
    if args.leave_safe_mode:
        Boot(args.state_dir).leave()


def _restart_on_new_code(board, loaded, con):
    # A board's reset runs whatever an update installed; this process has
    # the old modules loaded, so a reset that changes the code restarts the
    # process, as a reset would restart the board (without --leave-safe-mode,
    # which is for the first start only).
    from simulator.start import boot_plan

    def on_reset():
        app_now, trial = boot_plan(board.storage)
        if app_now == loaded[0] and not trial:
            return  # the same code, no update to settle: restart in-process
        print("simulator: reset into new code, restarting the process", file=sys.stderr, flush=True)
        if con is not None:
            con.close()
        argv = [a for a in sys.argv if a not in ("--leave-safe-mode", "--factory-reset")]
        sys.stdout.flush()
        sys.stderr.flush()
        os.execv(sys.executable, [sys.executable] + argv)

    board.on_reset = on_reset


def _terminate(signum, frame):
    # A running app stops the way a requested stop does (its tasks end, the
    # listener closes, the motors stop), from a callback of its own loop, so
    # no exception lands inside a socket write or a task step.
    app = _BOARD[0] and getattr(_BOARD[0], "app", None)
    loop = None
    try:
        loop = asyncio.get_running_loop()
    except RuntimeError:  # before or after the loop
        pass
    if app is None or loop is None:
        raise SystemExit(0)
    loop.set_exception_handler(_quiet)
    loop.call_soon_threadsafe(app.stop, "terminated")


def _quiet(loop, context):
    # CPython 3.11's stream server asks a connection task cancelled before
    # its first step for its exception (3.12 checks first): asyncio.run's
    # final cancel of connections just accepted would log that traceback.
    if isinstance(context.get("exception"), asyncio.CancelledError):
        return
    loop.default_exception_handler(context)


_BOARD = [None]


def announce_ble(args, argv):
    # --radio applies only to a state dir that holds no mode: when the stored
    # one differs, say so, with the ways out, rather than boot it silently.
    mode = boot_mode(args)
    if mode == args.radio:
        return
    reset = ("make sim-reset" if os.environ.get("SIM_VIA") == "make"
             else started_as(argv, add=("--factory-reset",)))
    if mode == "ble":
        say("the state dir %s holds BLE as the boot mode (stored by `ble` or \"Switch to BLE\"; --radio only "
            "applies when it holds none), so there is no HTTP: type `wi` here to switch back to WiFi, or start "
            "from factory state with %s" % (args.state_dir, reset))
    else:
        say("the state dir %s holds WiFi as the boot mode (stored by `wi`; --radio only applies when it holds "
            "none), so --radio ble does not apply and BLE runs only as the fallback: type `ble` here to switch "
            "to BLE, or start from factory state with %s" % (args.state_dir, reset))


def say(line):
    print("sim: " + line, file=sys.stderr, flush=True)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    # A busy port is no crash: one line, before the app (and its crash count) starts.
    why = port_in_use("127.0.0.1", args.http_port)
    if why:
        say("127.0.0.1:%d is in use (%s): stop what holds it (another simulator?) or choose another port, "
            "e.g. %s" % (args.http_port, why, started_as(argv, drop=("--http-port", str(args.http_port)),
                                                         add=("--http-port", str(args.http_port + 1)))))
        return 2
    if args.runtime == "micropython":
        from simulator.unix import launch, unsupported

        why = unsupported(args)
        if why:
            say(why)
            return 2
        prepare(args, argv)
        announce_ble(args, argv)
        return launch(args)  # the same application under the unix port
    if args.lib:
        say("--lib runs a deployed .mpy tree, which only MicroPython loads: add --runtime micropython")
        return 2
    signal.signal(signal.SIGTERM, _terminate)
    # Ctrl-C stops the simulator even when it was started with SIGINT ignored
    # (a background job of a script inherits that, and CPython keeps it), as
    # the unix port's launcher does (simulator/unix.py)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    os.makedirs(args.state_dir, exist_ok=True)
    if args.console_pty:
        con = PtyConsole(args.console_pty)
        say("console on %s (%s): open it with a terminal program, e.g. picocom %s" % (
            args.console_pty, con.path, args.console_pty))
    else:
        con = None if args.no_console else StdioConsole(exit_at_eof=args.exit_at_eof)
    # Commands piped in: stdout carries only their answers, the log goes to stderr.
    out = sys.stdout if con is None or con.interactive else sys.stderr

    def log(*a):
        print(*a, file=out, flush=True)
        if args.console_pty:  # a board's log is on its console UART too
            con.write((" ".join(str(x) for x in a) + "\r\n").encode())

    # As main.py on a board (ota.start): the update's app, if one was
    # installed, before any of the package is imported for good.
    from esp32motor import ota

    trial = ota.choose(args.state_dir, log)
    from simulator.start import boot_plan, make_board, run

    prepare(args, argv)
    board = _BOARD[0] = make_board(args)
    announce_ble(args, argv)
    _restart_on_new_code(board, boot_plan(args.state_dir), con)
    return run(board, con, out, trial)


if __name__ == "__main__":
    sys.exit(main())
