# Pure-Python twin of the C module's stbus.Bus (firmware/cmodules/stbus), used
# when `import stbus` fails. Same API and the same transaction:
#   Bus(stream, *, echo=False, timeout_us=3000)
#   transact(tx, rx, n) -> int   flush stale input, write tx, wait for TX done,
#                                drop len(tx) echo bytes if echo, then read up to
#                                n bytes into rx until they arrived or timeout_us
#                                passed; returns the count
#   write(tx)                    the same with no reply expected
#   set_timeout(us), close(); attributes timeout_us and echo
# stream: machine.UART on the device, or any object with write(buf), any() and
# readinto(buf) or read(n) (the host's serial adapter, the virtual bus).
try:
    from time import ticks_diff, ticks_us

    _idle = None  # on the device a transaction is a short busy wait, as in C
except ImportError:
    import time as _time

    def ticks_us():
        return _time.monotonic_ns() // 1000

    def ticks_diff(a, b):
        return a - b

    def _idle():
        _time.sleep(0.0001)  # do not spin a host core at 100 %


_EBADF = 9
_EBUSY = 16
_MAX_TIMEOUT_US = 60000000


def _check_timeout(us):
    if not isinstance(us, int) or us < 0 or us > _MAX_TIMEOUT_US:
        raise ValueError("timeout_us out of 0..60000000")
    return us


class Bus:
    def __init__(self, stream, *, echo=False, timeout_us=3000):
        self._s = stream
        self.echo = bool(echo)
        self._timeout = _check_timeout(timeout_us)
        self._busy = False
        self._scratch = bytearray(32)
        self._smv = memoryview(self._scratch)
        self._rx = None
        self._rxmv = None
        self._readinto = getattr(stream, "readinto", None)
        self._txdone = getattr(stream, "flush", None)

    def __repr__(self):
        return "Bus(%r, echo=%s, timeout_us=%d%s)" % (
            self._s, self.echo, self._timeout, ", closed" if self._s is None else "")

    @property
    def timeout_us(self):
        return self._timeout

    @timeout_us.setter
    def timeout_us(self, us):
        self._timeout = _check_timeout(us)  # checked as the C attribute is

    def set_timeout(self, us):
        self._timeout = _check_timeout(us)

    def close(self):
        s = self._s
        self._s = None
        if s is not None and hasattr(s, "close"):
            s.close()

    def write(self, tx):
        self._run(tx, None, 0)

    def transact(self, tx, rx, n):
        if n < 0 or n > len(rx):
            raise ValueError("n must be 0..len(rx)")
        return self._run(tx, rx, n)

    def _run(self, tx, rx, n):
        if self._s is None:
            raise OSError(_EBADF)
        if self._busy:
            raise OSError(_EBUSY)
        self._busy = True
        try:
            return self._transact(tx, rx, n)
        finally:
            self._busy = False

    def _transact(self, tx, rx, n):
        s = self._s
        self._flush_input()  # a late reply to an earlier request
        ntx = len(tx)
        if ntx:
            s.write(tx)
            if self._txdone is not None:
                self._txdone()  # the timeout counts from the end of TX
        if self.echo and ntx:
            if self._read(None, ntx) < ntx:
                return 0  # the echo never completed, so no reply can follow it
        if n == 0:
            return 0
        if rx is not self._rx:
            self._rx = rx
            self._rxmv = memoryview(rx)
        return self._read(self._rxmv, n)

    def _flush_input(self):
        s = self._s
        k = s.any()
        while k:
            self._take(self._smv, min(k, 32))
            k = s.any()

    def _take(self, mv, k):
        # Read exactly the k bytes any() reported into mv[:k].
        if self._readinto is not None:
            got = self._readinto(mv[:k])
            return got or 0
        data = self._s.read(k) or b""
        mv[: len(data)] = data
        return len(data)

    def _read(self, mv, n):
        # Into mv[:n], or discard n bytes when mv is None. Polls at least once.
        s = self._s
        t0 = ticks_us()
        got = 0
        while True:
            k = s.any()
            if k:
                want = n - got
                if mv is None:
                    want = min(want, 32)
                    got += self._take(self._smv, min(k, want))
                else:
                    got += self._take(mv[got:], min(k, want))
                if got >= n:
                    return got
                continue
            if ticks_diff(ticks_us(), t0) >= self._timeout:
                return got
            if _idle is not None:
                _idle()
