# The console's line editor: bytes in, finished lines out, with echo,
# backspace, history and '*' for secret words; and the console session that
# feeds it and runs each line (table.execute). Loaded with the first byte
# typed on the console; released by the face when the console is idle.
import asyncio

from ..compat import const, ticks_diff
from . import ERASE, MAX_LINE, POLL_MS, PROMPT, TOO_LONG

_HISTORY = const(8)
IDLE_MS = const(10000)  # ms without a byte after which the console lets this module go
_BURST = const(64)      # bytes handled before yielding to other tasks
_RUBOUT = b"\x08 \x08"


def _lead(c):
    # True for a byte that starts a character (not a UTF-8 continuation).
    return (c & 0xC0) != 0x80


_SECRET = ["", -1]  # the verb secret_from looked up last, and its first secret word


def secret_from(buf):
    # Byte offset in a typed line from which it is secret, or -1: the verb
    # table says which word of a verb is the first secret one (wifi, set).
    i = 0
    n = len(buf)
    word = 0
    limit = -1
    while i < n:
        while i < n and buf[i] == 0x20:
            i += 1
        if i >= n:
            break
        if word == limit:
            return i
        j = i
        while j < n and buf[j] != 0x20:
            j += 1
        if word == 0:
            try:
                verb = bytes(buf[i:j]).decode()
            except UnicodeError:
                return -1
            if verb != _SECRET[0]:  # every key typed asks again: the table is read once per verb
                from . import table  # the verb table loads with the first word typed

                _SECRET[0], _SECRET[1] = verb, table.secret(verb)
            limit = _SECRET[1]
            if limit < 0:
                return -1
        word += 1
        i = j
    return -1


class LineEditor:
    # feed(byte) -> None while a line is being typed, the line as bytes when
    # it ends (CR, LF or CRLF), or TOO_LONG. Echo, backspace, history and
    # redraws go to write() only when echo is on (a terminal on the line).
    # secret(buf) -> byte offset from which the line is shown as '*', or -1.
    # history and cr: what an earlier editor left (the console face keeps
    # them while no session is loaded).
    def __init__(self, write, echo=True, secret=None, nl=b"\r\n", prompt=PROMPT, max_len=MAX_LINE,
                 history=None, cr=False):
        self.write = write
        self.echo = echo
        self.secret = secret
        self.nl = nl
        self.prompt = prompt
        self.max_len = max_len
        self._b = bytearray(max_len)  # the line, allocated once
        self._mv = memoryview(self._b)
        self.n = 0
        self.history = [] if history is None else history
        self._hpos = 0        # 0: the line being typed; n: n-th most recent
        self._draft = b""
        self._over = False    # the line passed max_len: discard to its end
        self.cr = cr          # last byte was CR: a following LF is swallowed
        self._esc = 0         # 1 after ESC, 2 inside ESC [ ... or ESC O ...
        self._one = bytearray(1)

    def feed(self, c):
        if self._esc:
            if self._escape(c):
                return None
        if c == 0x0A and self.cr:
            self.cr = False
            return None
        self.cr = c == 0x0D
        if c == 0x0D or c == 0x0A:
            return self._enter()
        if c == 0x1B:
            self._esc = 1
        elif c == 0x08 or c == 0x7F:
            self._backspace()
        elif c == 0x15:  # Ctrl-U: clear the line
            self._set(b"")
        elif c == 0x09:
            self._insert(0x20)
        elif c >= 0x20:
            self._insert(c)
        # other control bytes are ignored
        return None

    def text(self):
        return bytes(self._mv[:self.n])

    def idle(self):
        # True when nothing is pending: an empty line (no secret word being
        # typed), no escape sequence begun, no history line recalled.
        return not self.n and not self._esc and not self._hpos

    def _secret(self):
        return self.secret(self._mv[:self.n]) if self.secret else -1

    # --- display ------------------------------------------------------
    def visible(self):
        k = self._secret()
        if k < 0 or k >= self.n:
            return self.text()
        stars = 0
        for i in range(k, self.n):
            if _lead(self._b[i]):
                stars += 1
        return bytes(self._mv[:k]) + b"*" * stars

    def show(self):
        # The prompt and the partial line, on a fresh line.
        if self.echo:
            self.write(self.prompt + self.visible())

    def hide(self):
        if self.echo:
            self.write(ERASE)

    # --- editing ------------------------------------------------------
    def _insert(self, c):
        if self._over:
            return
        if self.n >= self.max_len:
            self._over = True
            if self.echo:
                self.write(b"\x07")  # bell: the rest of the line is dropped
            return
        self._b[self.n] = c
        self.n += 1
        if not self.echo:
            return
        k = self._secret()
        if 0 <= k < self.n:
            if _lead(c):
                self.write(b"*")
        else:
            self._one[0] = c
            self.write(self._one)

    def _backspace(self):
        if self._over or not self.n:
            return
        i = self.n - 1
        while i > 0 and not _lead(self._b[i]):
            i -= 1
        self.n = i
        if self.echo:
            self.write(_RUBOUT)

    def _set(self, text):
        for i in range(len(text)):
            self._b[i] = text[i]
        self.n = len(text)
        self._over = False
        if self.echo:
            self.write(ERASE)
            self.show()

    def _enter(self):
        if self.echo:
            self.write(self.nl)
        line = self.text()
        over = self._over
        self.n = 0
        self._over = False
        self._hpos = 0
        if over:
            return TOO_LONG
        if line.strip() and not (self.secret and self.secret(line) >= 0):
            h = self.history
            if not h or h[-1] != line:
                h.append(line)
                if len(h) > _HISTORY:
                    h.pop(0)
        return line

    def _escape(self, c):
        # Returns True when c was part of an escape sequence.
        if c < 0x20:  # a control byte (Enter) ends a broken sequence
            self._esc = 0
            return False
        if self._esc == 1:
            self._esc = 2 if c == 0x5B or c == 0x4F else 0  # '[' or 'O'
            return True
        if 0x40 <= c <= 0x7E:  # final byte
            self._esc = 0
            if c == 0x41:
                self._recall(1)
            elif c == 0x42:
                self._recall(-1)
        return True

    def _recall(self, step):
        h = self.history
        pos = self._hpos + step
        if pos < 0 or pos > len(h):
            return
        if self._hpos == 0:
            self._draft = self.text()
        self._hpos = pos
        self._set(h[-pos] if pos else self._draft)


class Console:
    # One console on one byte stream `io`:
    #   io.interactive  a terminal: echo, prompt and redraws
    #   io.getc()       next byte, None when none is waiting, -1 when input closed
    #   io.write(bytes)
    #   io.newline      optional: what ends a line (CRLF on a terminal, else LF)
    # history, cr: the last session's (see LineEditor).
    def __init__(self, app, io, history=None, cr=False):
        self.app = app
        self.io = io
        interactive = bool(io.interactive)
        # a terminal on UART0 needs CRLF; a host tty adds the CR itself
        self.nl = getattr(io, "newline", b"\r\n" if interactive else b"\n")
        self.editor = LineEditor(io.write, interactive, secret_from, self.nl, history=history, cr=cr)
        self.busy = False  # a command is running: no prompt until it answers

    def draw(self, on):
        # The Log guard (see console.Log): hides the prompt and the line being
        # typed, or (on) draws them again; not while a command runs.
        if not self.busy:
            if on:
                self.editor.show()
            else:
                self.editor.hide()

    async def line(self, result):
        # Runs one finished line from the editor and prints its answer.
        self.busy = True
        try:
            up = self.app.up
            if up is not None and not up.is_set():
                # typed (or piped) during boot: run once the app is up, so
                # the answer sees what the board has come up with
                await up.wait()
            if result == TOO_LONG:
                lines = ["error: line longer than %d bytes, discarded" % MAX_LINE]
            else:
                from . import table  # loaded by the first line typed

                lines = await table.execute(self.app, result)
            for s in lines:
                self.io.write(s.encode() + self.nl)
        finally:
            self.busy = False
        self.draw(True)

    async def feed(self, data):
        # Bytes as they arrive (tests feed whole scripts this way).
        for c in data:
            r = self.editor.feed(c)
            if r is not None:
                await self.line(r)

    async def _hand_over(self):
        # A command (bridge usb) takes the byte stream; the console is back
        # when it returns, with its closing line.
        run = self.app.takeover
        self.app.takeover = None
        self.busy = True
        try:
            line = await run(self.io)
            self.io.write(line.encode() + self.nl)
        finally:
            self.busy = False
        self.draw(True)

    async def serve(self, c):
        # The console task from the first byte typed (c) until input closes
        # (-> False) or the console is idle (-> True): IDLE_MS without a byte
        # since the last one or the last answer, nothing pending in the
        # editor (a command's run and a takeover are done by then).
        io = self.io
        board = self.app.board
        n = 0
        last = board.ticks_ms()
        while True:
            if c is None:
                n = 0
                if self.editor.idle() and ticks_diff(board.ticks_ms(), last) >= IDLE_MS:
                    return True
                await board.sleep_ms(POLL_MS)
            elif c < 0:
                return False
            else:
                r = self.editor.feed(c)
                if r is not None:
                    await self.line(r)
                    if self.app.takeover is not None:
                        await self._hand_over()
                last = board.ticks_ms()
                n += 1
                if n >= _BURST:
                    n = 0
                    await asyncio.sleep(0)
            c = io.getc()
