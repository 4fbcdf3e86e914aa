# CPython/MicroPython differences, kept in one place.
try:
    from micropython import const
except ImportError:

    def const(x):
        return x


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
