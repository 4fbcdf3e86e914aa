# Pure-Python twin of the C module's stbus.Bus (firmware/cmodules/stbus), used
# when `import stbus` fails. Same API and the same transaction:
#   Bus(stream, *, echo=False, timeout_us=3000)
#   transact(tx, rx, n) -> int   flush stale input, write tx, wait for TX done,
#                                drop len(tx) echo bytes if echo (bytes that are not
#                                tx end it: no reply), then read up to
#                                n bytes into rx until they arrived or timeout_us
#                                passed; returns the count
#   write(tx)                    the same with no reply expected
#   start(tx, rx, n), poll(slice_us=2000) -> int
#                                the same transaction in steps, for an event
#                                loop: start flushes and writes (returns once
#                                TX is done); each poll waits at most slice_us
#                                and returns -1 while the reply is still due,
#                                then the count (the transaction is over)
#   set_timeout(us), close(); attributes timeout_us and echo
# stream: machine.UART on the device, or any object with write(buf), any() and
# readinto(buf) or read(n) (the host's serial adapter, the virtual bus).
from ..compat import const, ticks_diff

try:
    from time import ticks_us

    _idle = None  # on the device a transaction is a short busy wait, as in C
except ImportError:
    from time import monotonic_ns, sleep

    ticks_us = lambda: monotonic_ns() // 1000  # noqa: E731
    _idle = lambda: sleep(0.0001)  # noqa: E731 (do not spin a host core at 100 %)


_EBADF = const(9)
_EBUSY = const(16)
_EINVAL = const(22)
_SLICE_US = const(2000)  # longest one poll() holds the caller (the event loop)
_MAX_TIMEOUT_US = const(60000000)


class Bus:
    def __init__(self, stream, *, echo=False, timeout_us=3000):
        self._s = stream
        self.echo = bool(echo)
        self.set_timeout(timeout_us)
        self._busy = False
        self._smv = memoryview(bytearray(32))  # discarded bytes land here
        self._rx = None
        self._rxmv = None
        self._tx = b""
        self._ntx = 0
        self._readinto = getattr(stream, "readinto", None)
        self._txdone = getattr(stream, "flush", None)

    def __repr__(self):
        return "Bus(%r, echo=%s, timeout_us=%d%s)" % (
            self._s, self.echo, self._timeout, ", closed" if self._s is None else "")

    def set_timeout(self, us):
        if not isinstance(us, int) or us < 0 or us > _MAX_TIMEOUT_US:
            raise ValueError("timeout_us out of 0..60000000")
        self._timeout = us

    timeout_us = property(lambda self: self._timeout, set_timeout)  # checked as the C attribute is
    stream = property(lambda self: self._s)  # the bridge's twin forwards on it

    def close(self):
        s = self._s
        self._s = None
        if s is not None and hasattr(s, "close"):
            s.close()

    def write(self, tx):
        self.transact(tx, b"", 0)

    def transact(self, tx, rx, n):
        self.start(tx, rx, n)
        while True:
            r = self.poll(_MAX_TIMEOUT_US)
            if r >= 0:
                return r

    def start(self, tx, rx, n):
        if n < 0 or n > len(rx):
            raise ValueError("n must be 0..len(rx)")
        s = self._s
        if s is None:
            raise OSError(_EBADF)
        if self._busy:
            raise OSError(_EBUSY)
        self._busy = True
        try:
            k = s.any()
            while k:  # a late reply to an earlier request
                self._take(self._smv, min(k, 32))
                k = s.any()
            ntx = len(tx)
            if ntx:
                s.write(tx)
                if self._txdone is not None:
                    self._txdone()  # the timeout counts from the end of TX
        except BaseException:
            self._busy = False
            raise
        if rx is not self._rx:
            self._rx = rx
            self._rxmv = memoryview(rx)
        self._n = n
        self._got = 0
        self._skip = ntx if self.echo else 0
        self._tx = tx  # the echo must be these bytes
        self._ntx = ntx
        self._t0 = ticks_us()

    def poll(self, slice_us=_SLICE_US):
        # Reads what arrived, waiting at most slice_us; -1: still due.
        if not self._busy:
            raise OSError(_EINVAL)
        s = self._s
        if s is None:
            self._busy = False
            raise OSError(_EBADF)
        t1 = ticks_us()
        try:
            while True:
                k = s.any()
                if self._skip:  # the echo of what we sent
                    if k:
                        at = self._ntx - self._skip
                        got = self._take(self._smv, min(k, self._skip, 32))
                        tx, smv = self._tx, self._smv
                        for i in range(got):
                            if smv[i] != tx[at + i]:  # not our request (a late echo, a collision): no reply
                                return self._end(0)
                        self._skip -= got
                        if not self._skip:
                            self._t0 = ticks_us()  # and the timeout again after it
                        continue
                    if ticks_diff(ticks_us(), self._t0) >= self._timeout:
                        return self._end(0)  # the echo never completed, so no reply can follow it
                else:
                    n, got = self._n, self._got
                    if got >= n:
                        return self._end(got)
                    if k:
                        self._got = got + self._take(self._rxmv[got:], min(k, n - got))
                        continue
                    if ticks_diff(ticks_us(), self._t0) >= self._timeout:
                        return self._end(got)
                if ticks_diff(ticks_us(), t1) >= slice_us:
                    return -1
                if _idle is not None:
                    _idle()
        except BaseException:
            self._busy = False
            raise

    def _end(self, r):
        self._busy = False
        return r

    def _take(self, mv, k):
        # Read exactly the k bytes any() reported into mv[:k].
        if self._readinto is not None:
            return self._readinto(mv[:k]) or 0
        data = self._s.read(k) or b""
        mv[: len(data)] = data
        return len(data)
