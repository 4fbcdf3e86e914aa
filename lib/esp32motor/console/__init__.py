# The serial console. This face: the app's log and the console task, which
# polls until a byte is typed. Its parts load on first use:
#   session.py  the line editor and the session feeding it, with the first byte
#   table.py    the verb table and the motor and servo verbs, with the first word
#   st.py       the `st` verbs, with the first of them typed
#   setup.py, info.py, help.py, ota.py  the setup verbs, status/battery/
#               config/version, `help` and `ota`: loaded for each such line
#               and released after it
# The session, the table and st leave again when the console is idle
# (session.IDLE_MS without a byte, an empty line, nothing pending): the next
# byte loads them, and the history outlives them here. A console nobody uses
# costs little heap. The board gives the byte stream: UART0 on the ESP32,
# stdin/stdout in the simulator.
from ..compat import const

MAX_LINE = const(256)   # bytes; longer lines are rejected whole
POLL_MS = const(20)     # ms between looks for a byte while none is waiting
TOO_LONG = -1           # LineEditor.feed() result for an overlong line

# Verbs from outside the package (the simulator's `screen`,
# tools/simulator/start.py), listed after table.VERBS: (entry as in VERBS,
# with its function field naming the function given, the function, its help
# text). Here, not in table.py, so they outlive the table's release.
OUTSIDE = []

PROMPT = b"> "
ERASE = b"\r\x1b[K"      # to column 0, clear to end of line


class Log:
    # The app's log. The console sets `guard`, a function draw(on), so a log
    # line printed while someone types hides the prompt and partial line
    # (draw(False)), then redraws them (draw(True)).
    def __init__(self, out):
        self.out = out
        self.guard = None

    def __call__(self, *args, **kw):
        g = self.guard
        if g is not None:
            g(False)
        try:
            self.out(*args, **kw)
        finally:
            if g is not None:
                g(True)


async def run(app):
    # The app's console task; ends when the board has none or input closes.
    # It only polls until a byte is typed: the session (session.Console)
    # loads then, and runs until the console is idle or input closes; then
    # its parts are released and this polls again. The history is kept here
    # for the next session, with whether the last byte was CR (a following
    # LF is still swallowed).
    io = app.board.console()
    if io is None:
        return
    def guard(on):
        # while no session is loaded: the empty editor's drawing
        if io.interactive:
            io.write(PROMPT if on else ERASE)

    from .. import release

    log = app.log if isinstance(app.log, Log) else None
    drawn = guard  # the guard this task set in the log
    if log:
        log.guard = guard
    history = []
    cr = False
    skip = False  # a session failed within a line: the rest of it is dropped
    # a terminal on UART0 needs CRLF; a host tty adds the CR itself
    nl = getattr(io, "newline", b"\r\n" if io.interactive else b"\n")
    try:
        if io.interactive:
            io.write(b"console ready, type help" + nl)
            guard(True)
        while True:
            c = io.getc()
            while c is None:
                await app.board.sleep_ms(POLL_MS)
                c = io.getc()
            if c < 0:
                break
            end = c == 0x0D or c == 0x0A
            if skip:
                skip, cr = not end, c == 0x0D
                continue
            con = None
            try:
                from .session import Console  # loaded with the first byte typed

                con = Console(app, io, history, cr)
                if log and log.guard is drawn:
                    log.guard = drawn = con.draw
                idle = await con.serve(c)
                cr = con.editor.cr
            except Exception as e:
                # A part that cannot load (a MemoryError on a board) or
                # fails must not end the app: said, and the rest of its
                # line dropped (no password after it is echoed or run).
                idle = True
                skip = not con.editor.idle() if con else not end
                cr = con.editor.cr if con else c == 0x0D
                io.write((nl if io.interactive else b"")
                         + ("error: console failed (%s); the rest of the line is dropped" % e).encode() + nl)
                guard(True)
            if log and log.guard is drawn:
                log.guard = guard
            drawn = guard
            con = Console = None  # nothing here holds the session's code now
            # the parts of single lines (setup, help, ...) are gone already
            for name in ("st", "table", "session"):
                release(__name__ + "." + name)
            if not idle:
                break
    finally:
        if log and log.guard is drawn:
            log.guard = None
    app.log("console: input closed, other interfaces keep running")
