# CPython/MicroPython differences, kept in one place.
try:
    from micropython import const
    from collections import OrderedDict as ordered  # this port's dicts keep no order
except ImportError:

    def const(x):
        return x

    ordered = dict  # CPython's keep insertion order


def obj(*kv):
    # A JSON object with its keys in the order given: the API reference's
    # order, on both runtimes. obj("a", 1, "b", 2) -> {"a": 1, "b": 2}.
    # (MicroPython's OrderedDict never equals a dict: the HTTP layer makes
    # these for the JSON text; commands return plain dicts.)
    d = ordered()
    for i in range(0, len(kv), 2):
        d[kv[i]] = kv[i + 1]
    return d


def in_order(d, keys):
    # d's items in the order of keys (every key of d), for the JSON text.
    o = ordered()
    for k in keys:
        o[k] = d[k]
    return o


async def settle(r):
    # A command's or a handler's result, awaited when it is a coroutine (the
    # ST3215 verbs are async, the others not): every front end takes both.
    return (await r) if hasattr(r, "send") else r


try:
    from time import ticks_diff, ticks_ms
except ImportError:
    import time as _time

    def ticks_ms():
        return int(_time.monotonic() * 1000)

    def ticks_diff(a, b):
        return a - b


try:
    from gc import mem_free
except ImportError:

    def mem_free():
        return None
