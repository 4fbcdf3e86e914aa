# What the network front ends (the REST API, the TCP servo-bus bridge) and
# the update check share about a client: its secret compared in constant
# time, and what a refused client still sends read and dropped. Core: it
# imports nothing above it.
import asyncio

from .compat import const

_DRAIN_MAX = const(131072)  # bytes a refusal reads and drops, at most
_DRAIN_IDLE_S = 0.2         # ... until the client has been quiet this long


def same(expected, given):
    # Constant time in the length of `expected` (the setting, or the digest
    # the board computed): every byte is compared, a wrong length too, with
    # no early exit. `given` is the client's text.
    a, b = expected.encode(), given.encode()
    n = len(b)
    diff = len(a) ^ n
    for i in range(len(a)):
        diff |= a[i] ^ (b[i] if i < n else 0)
    return diff == 0


async def drain(stream):
    # A refused client's unread bytes, read and dropped: closing a socket
    # with data still queued sends a reset, and the client can lose the
    # answer (MicroPython reads only what it is asked for). Bounded in bytes
    # and by the client's pauses, so no client can keep the task here.
    left = _DRAIN_MAX
    try:
        while left > 0:
            b = await asyncio.wait_for(stream.read(1024), _DRAIN_IDLE_S)
            if not b:
                return
            left -= len(b)
    except (asyncio.TimeoutError, OSError):
        pass
