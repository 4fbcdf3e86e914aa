# Serial console: the loop that feeds the line editor (line_editor) one byte
# at a time, so the event loop never blocks on input, and runs each line
# through the command table (console_cmds). The board gives the byte stream:
# UART0 on the ESP32, stdin/stdout in the simulator. The editor loads with
# the first byte typed, the table with the first line: a console nobody uses
# costs little heap.
import asyncio

from .compat import const

MAX_LINE = const(256)   # bytes; longer lines are rejected whole
_POLL_MS = const(20)
_BURST = const(64)      # bytes handled before yielding to other tasks
TOO_LONG = -1           # LineEditor.feed() result for an overlong line

PROMPT = b"> "
ERASE = b"\r\x1b[K"      # to column 0, clear to end of line


class Log:
    # The app's log. The console sets `guard` so a log line printed while
    # someone types hides the prompt and partial line, then redraws them.
    def __init__(self, out):
        self.out = out
        self.guard = None

    def __call__(self, *args, **kw):
        g = self.guard
        if g is not None:
            g.draw(False)
        try:
            self.out(*args, **kw)
        finally:
            if g is not None:
                g.draw(True)


class Console:
    # One console on one byte stream `io`:
    #   io.interactive  a terminal: echo, prompt and redraws
    #   io.getc()       next byte, None when none is waiting, -1 when input closed
    #   io.write(bytes)
    #   io.newline      optional: what ends a line (CRLF on a terminal, else LF)
    def __init__(self, app, io):
        self.app = app
        self.io = io
        self.interactive = bool(io.interactive)
        # a terminal on UART0 needs CRLF; a host tty adds the CR itself
        self.nl = getattr(io, "newline", b"\r\n" if self.interactive else b"\n")
        self.editor = None  # a LineEditor from the first byte typed
        self.busy = False  # a command is running: no prompt until it answers

    def edit(self, c):
        # The editor's feed(c); until the first byte, draw() stands in for it.
        if self.editor is None:
            from .line_editor import LineEditor, secret_from

            self.editor = LineEditor(self.io.write, self.interactive, secret_from, self.nl)
        return self.editor.feed(c)

    def draw(self, on):
        # The Log guard (see Log): hides the prompt and the line being typed,
        # or (on) draws them again; not while a command runs.
        if self.busy:
            pass
        elif self.editor:
            if on:
                self.editor.show()
            else:
                self.editor.hide()
        elif self.interactive:
            self.io.write(PROMPT if on else ERASE)

    async def line(self, result):
        # Runs one finished line from the editor and prints its answer.
        self.busy = True
        try:
            if result == TOO_LONG:
                lines = ["error: line longer than %d bytes, discarded" % MAX_LINE]
            else:
                from . import console_cmds  # loaded by the first line typed

                lines = await console_cmds.execute(self.app, result)
            for s in lines:
                self.io.write(s.encode() + self.nl)
        finally:
            self.busy = False
        self.draw(True)

    async def feed(self, data):
        # Bytes as they arrive (tests feed whole scripts this way).
        for c in data:
            r = self.edit(c)
            if r is not None:
                await self.line(r)

    async def serve(self):
        io = self.io
        if self.interactive:
            io.write(b"console ready, type help" + self.nl)
            self.draw(True)
        n = 0
        while True:
            c = io.getc()
            if c is None:
                n = 0
                await self.app.board.sleep_ms(_POLL_MS)
                continue
            if c < 0:
                return
            r = self.edit(c)
            if r is not None:
                await self.line(r)
            n += 1
            if n >= _BURST:
                n = 0
                await asyncio.sleep(0)


async def run(app):
    # The app's console task; ends when the board has none or input closes.
    make = getattr(app.board, "console", None)
    io = make() if make else None
    if io is None:
        return
    con = Console(app, io)
    log = app.log
    guarded = isinstance(log, Log)
    if guarded:
        log.guard = con
    try:
        await con.serve()
    finally:
        if guarded and log.guard is con:
            log.guard = None
    app.log("console: input closed, other interfaces keep running")
