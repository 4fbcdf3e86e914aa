# The simulator's serial console: the process's stdin/stdout standing in
# for UART0 (host only), on CPython and on the MicroPython unix port. On a
# terminal, the terminal stops echoing and buffering lines (the firmware's
# line editor echoes, as on the board) and is restored on exit; Ctrl-C still
# interrupts. On a pipe: no echo, no prompt, one answer line per command.
import select
import sys

try:
    import os
    import signal

    def _read(fd):
        return os.read(fd, 512)

    def _end_of_input():  # the simulator's SIGTERM path: motors off, exit 0
        os.kill(os.getpid(), signal.SIGTERM)
except ImportError:  # the unix port: no signal module, no os.read
    _byte = bytearray(1)

    def _read(fd):
        return bytes(_byte) if sys.stdin.buffer.readinto(_byte) == 1 else b""

    def _end_of_input():  # what mpy.py's stop pipe does for SIGTERM
        raise SystemExit(0)

import termios

_TermError = getattr(termios, "error", OSError)  # the port raises OSError
# termios lflag bits and cc slots (Linux): the port's termios names none
_ECHO = 0o10
_ICANON = 0o2
_VTIME = 5
_VMIN = 6


class StdioConsole:
    def __init__(self, fd_in=0, out=None, exit_at_eof=False):
        self.fd = fd_in
        self.exit_at_eof = exit_at_eof
        self.out = out or sys.stdout
        self.newline = b"\n"  # a tty turns it into CRLF (ONLCR), like print()
        self._saved = None
        self._data = b""
        self._i = 0
        self._eof = False
        self._poll = select.poll()
        self._poll.register(fd_in, select.POLLIN)
        try:
            self._saved = termios.tcgetattr(fd_in)
        except (OSError, _TermError):
            pass  # not a terminal
        self.interactive = self._saved is not None
        if self.interactive:
            # no echo, no line buffering, a byte at a time; signals kept
            # (what CPython's tty.setcbreak does)
            mode = list(self._saved)
            mode[3] &= ~(_ECHO | _ICANON)
            mode[6] = cc = list(mode[6])
            cc[_VMIN] = 1
            cc[_VTIME] = 0
            termios.tcsetattr(fd_in, 0, mode)  # 0: TCSANOW

    def getc(self):
        if self._i < len(self._data):
            c = self._data[self._i]
            self._i += 1
            return c
        if self._eof:
            # --exit-at-eof: the stop is under way, so the console waits for
            # it rather than end and log that the other interfaces keep running
            return None if self.exit_at_eof else -1
        if not self._poll.poll(0):
            return None
        try:
            data = _read(self.fd)
        except OSError:
            data = b""
        if not data:
            self._eof = True
            if self.exit_at_eof:
                _end_of_input()
                return None
            return -1
        self._data, self._i = data, 0
        return self.getc()

    def write(self, data):
        self.out.flush()  # keep order with print()ed log lines
        self.out.buffer.write(data)
        self.out.buffer.flush()

    def close(self):
        if self._saved is not None:
            termios.tcsetattr(self.fd, 0, self._saved)
            self._saved = None


class PtyConsole:
    # UART0 as a pty (--console-pty LINK): the port a board's USB serial chip
    # gives a PC. A terminal program (picocom, screen) types commands there,
    # and after `bridge usb` a servo tool opens the same port. The port stays
    # when a program closes it, as the board's does. The log goes there too,
    # as on the board, and to the simulator's stdout.
    interactive = True
    newline = b"\r\n"

    def __init__(self, link):
        import fcntl
        import tty

        self.master, self._slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self._slave)  # bytes pass untouched: servo packets, Ctrl-C
        fl = fcntl.fcntl(self.master, fcntl.F_GETFL)
        fcntl.fcntl(self.master, fcntl.F_SETFL, fl | os.O_NONBLOCK)
        self.path = os.ttyname(self._slave)
        self.link = link
        if os.path.islink(link):
            os.unlink(link)
        os.symlink(self.path, link)
        self._data = b""
        self._i = 0

    def getc(self):
        if self._i < len(self._data):
            c = self._data[self._i]
            self._i += 1
            return c
        try:
            data = os.read(self.master, 512)
        except BlockingIOError:
            return None
        except OSError:  # EIO: nobody has the port open (cannot happen while we hold it)
            return None
        self._data, self._i = data, 0
        return self.getc() if data else None

    def write(self, data):
        try:
            os.write(self.master, data)
        except BlockingIOError:
            pass  # nobody reads the port: a board's USB chip drops the bytes too

    def close(self):
        try:
            if os.readlink(self.link) == self.path:
                os.unlink(self.link)
        except OSError:
            pass
        os.close(self._slave)
        os.close(self.master)
