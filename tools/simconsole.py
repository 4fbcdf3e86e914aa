# The simulator's serial console: the process's stdin/stdout standing in
# for UART0 (host only). On a terminal, the terminal stops echoing and
# buffering lines (the firmware's line editor echoes, as on the board) and
# is restored on exit; Ctrl-C still interrupts. On a pipe: no echo, no
# prompt, one answer line per command.
import os
import select
import signal
import sys


class StdioConsole:
    def __init__(self, fd_in=0, out=None, exit_at_eof=False):
        self.fd = fd_in
        self.exit_at_eof = exit_at_eof
        self.out = out or sys.stdout
        self.interactive = os.isatty(fd_in)
        self.newline = b"\n"  # a tty turns it into CRLF (ONLCR), like print()
        self._saved = None
        self._data = b""
        self._i = 0
        self._eof = False
        if self.interactive:
            import termios
            import tty

            self._saved = termios.tcgetattr(fd_in)
            tty.setcbreak(fd_in)  # no echo, no line buffering; signals kept

    def getc(self):
        if self._i < len(self._data):
            c = self._data[self._i]
            self._i += 1
            return c
        if self._eof:
            return -1
        if not select.select([self.fd], [], [], 0)[0]:
            return None
        try:
            data = os.read(self.fd, 512)
        except OSError:
            data = b""
        if not data:
            self._eof = True
            if self.exit_at_eof:  # the simulator's SIGTERM path: motors off, exit 0
                os.kill(os.getpid(), signal.SIGTERM)
            return -1
        self._data, self._i = data, 0
        return self.getc()

    def write(self, data):
        self.out.flush()  # keep order with print()ed log lines
        self.out.buffer.write(data)
        self.out.buffer.flush()

    def close(self):
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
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
