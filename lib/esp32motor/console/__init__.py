# The serial console. This face: the app's log and the console task, which
# only polls until the first byte typed. Its parts load on first use:
#   session.py  the line editor and the session feeding it, with the first byte
#   table.py    the verb table and the motor and servo verbs, with the first word
#   st.py       the `st` verbs, with the first of them typed
#   setup.py, info.py, help.py, ota.py  the setup verbs, status/battery/
#               config/version, `help` and `ota`: loaded for each such line
#               and released after it
# A console nobody uses costs little heap. The board gives the byte stream:
# UART0 on the ESP32, stdin/stdout in the simulator.
from ..compat import const

MAX_LINE = const(256)   # bytes; longer lines are rejected whole
POLL_MS = const(20)     # ms between looks for a byte while none is waiting
TOO_LONG = -1           # LineEditor.feed() result for an overlong line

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
    # It only polls until the first byte: the session (session.Console)
    # loads then.
    io = app.board.console()
    if io is None:
        return
    def guard(on):
        # until the first byte typed: the empty editor's drawing
        if io.interactive:
            io.write(PROMPT if on else ERASE)

    log = app.log
    guarded = isinstance(log, Log)
    if guarded:
        log.guard = guard
    try:
        if io.interactive:
            # a terminal on UART0 needs CRLF; a host tty adds the CR itself
            io.write(b"console ready, type help" + getattr(io, "newline", b"\r\n"))
            guard(True)
        c = io.getc()
        while c is None:
            await app.board.sleep_ms(POLL_MS)
            c = io.getc()
        if c >= 0:
            from .session import Console  # loaded with the first byte typed

            con = Console(app, io)
            if guarded and log.guard is guard:
                log.guard = guard = con.draw
            await con.serve(c)
    finally:
        if guarded and log.guard is guard:
            log.guard = None
    app.log("console: input closed, other interfaces keep running")
