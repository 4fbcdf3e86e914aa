# The simulator's entry under the MicroPython unix port, started by unix.py
# (`micropython -m simulator.mpy`) with sim.py's flags as JSON in SIM_FLAGS (this build of
# the port cannot take an argument over 255 bytes) and a pipe that carries
# SIGTERM ("t") and SIGINT ("i"): the same board and run loop as on CPython
# (start.py).
import json
import os
import select
import sys

from .board import SimBoard
from .console import StdioConsole

NEW_CODE = 75  # exit status: an update changed the code, the launcher starts the port again


class NewCode(BaseException):
    # board.reset() into other code: past the app's handlers, out of the process
    pass


class Flags:
    def __init__(self, values):
        for k in values:
            setattr(self, k, values[k])


class UnixSimBoard(SimBoard):
    # SimBoard plus the launcher's stop pipe, checked wherever a task sleeps
    # (the safety task does every 100 ms): a byte there ends the app the way
    # the signal does on CPython; a closed pipe (the launcher gone) too.
    stop_pipe = None
    _stop_poll = None

    def watch(self, fd):
        self.stop_pipe = open(fd, "rb")
        self._stop_poll = select.poll()
        self._stop_poll.register(self.stop_pipe, select.POLLIN)

    async def sleep_ms(self, ms):
        if self._stop_poll is not None and self._stop_poll.poll(0):
            what = self.stop_pipe.read(1)
            self._stop_poll = None
            if what == b"i":
                raise KeyboardInterrupt  # what Ctrl-C raises on the port
            app = getattr(self, "app", None)
            if app is None:
                raise SystemExit(0)
            app.stop("terminated")  # SIGTERM: a requested stop, as sim.py's handler does
        await SimBoard.sleep_ms(self, ms)

    def reset(self):
        # A board's reset runs whatever an update installed; this process has
        # the old modules loaded, so it ends and the launcher starts a new one
        # (CPython's sim.py execs itself instead).
        from .start import boot_plan

        SimBoard.reset(self)
        app_now, trial = boot_plan(self.storage)
        if app_now == self.loaded[0] and not trial:
            return  # the same code, no update to settle: restart in-process
        print("simulator: reset into new code, restarting the process", file=sys.stderr)
        raise NewCode()

    def ble(self, binding):
        # A stored BLE boot mode (say /radio/ble) lands here: said once, and
        # the console keeps working (`wi` goes back to WiFi).
        return _NoBle()


class _NoBle:
    async def run(self, gatt):
        gatt.log("ble: the MicroPython unix port has no BLE (the simulator's BLE is Bumble, on CPython); "
                 "BLE is off for this run")


def main(flags):
    args = Flags(json.loads(flags))
    con = None if args.no_console else StdioConsole(exit_at_eof=args.exit_at_eof)
    # Commands piped in: stdout carries only their answers, the log goes to stderr.
    out = sys.stdout if con is None or con.interactive else sys.stderr

    def log(*a):
        print(*a, file=out)
        out.flush()

    # As main.py on a board (ota.start): the update's app, if one was
    # installed, before any of the package is imported for good.
    from esp32motor import ota

    trial = ota.choose(args.state_dir, log)
    from .start import boot_plan, make_board, run

    board = make_board(args, UnixSimBoard)
    board.loaded = boot_plan(args.state_dir)
    board.watch(args.stop_fd)
    try:
        return run(board, con, out, trial)
    except NewCode:
        return NEW_CODE


if __name__ == "__main__":
    sys.exit(main(os.getenv("SIM_FLAGS")))
