# Helpers shared by the pure tests on CPython and in the MicroPython VM.
import os
import unittest

try:
    AsyncTestCase = unittest.IsolatedAsyncioTestCase
except AttributeError:
    AsyncTestCase = unittest.TestCase  # the VM runner awaits coroutine tests

DATA = __file__.rsplit("/", 2)[0] + "/data"
_count = [0]


def tempdir():
    try:
        import tempfile

        return tempfile.mkdtemp(prefix="esp32motor-")
    except ImportError:
        _count[0] += 1
        path = "/tmp/vm/t%d" % _count[0]
        os.mkdir(path)
        return path


def listdir(path):
    return sorted(os.listdir(path))


async def spin(n=20):
    # Let the app's tasks run n rounds (see simboard.yield_now).
    from simulator.board import yield_now

    for _ in range(n):
        await yield_now()


def make_app(motor_mode="four_motor", manual=True, **kw):
    # The real application on the simulated board with a manual clock.
    from esp32motor.app import App
    from simulator.board import Clock, SimBoard

    board = SimBoard(tempdir(), motor_mode=motor_mode, clock=Clock(manual=manual), **kw)
    logs = []
    app = App(board, log=lambda *a: logs.append(" ".join(str(x) for x in a)))
    app.logs = logs
    return app


def ws_frame(op, payload, fin=True, masked=True, rsv=0, length=None, mask=b"\x01\x02\x03\x04"):
    # A client WebSocket frame as a browser sends it (masked), or broken on
    # purpose (unmasked, RSV bits, a length that lies).
    n = len(payload) if length is None else length
    b0 = (0x80 if fin else 0) | rsv | op
    m = 0x80 if masked else 0
    if n < 126:
        head = bytes((b0, m | n))
    elif n < 65536:
        head = bytes((b0, m | 126)) + n.to_bytes(2, "big")
    else:
        head = bytes((b0, m | 127)) + n.to_bytes(8, "big")
    if not masked:
        return head + payload
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
