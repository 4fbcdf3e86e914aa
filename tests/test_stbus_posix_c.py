"""The stbus transaction (stbus_link.c) over the POSIX back end (stbus_posix.c), on a
pty with a fake servo thread on the master side. Same code the unix-port Bus runs."""
import ctypes
import errno
import os
import select
import threading
import time
import tty

import pytest

from test_stbus_core_c import BUILD, make, ref_packet


class Uart(ctypes.Structure):
    _fields_ = [("handle", ctypes.c_int), ("baud", ctypes.c_uint32)]


HOOK = ctypes.CFUNCTYPE(None, ctypes.c_void_p)


class Hooks(ctypes.Structure):
    _fields_ = [("wait_begin", HOOK), ("wait_end", HOOK), ("ctx", ctypes.c_void_p)]


@pytest.fixture(scope="module")
def lib():
    r = make("c-lib")
    assert r.returncode == 0, r.stdout + r.stderr
    lib = ctypes.CDLL(os.path.join(BUILD, "libstbus_host.so"))
    lib.stbus_uart_open.argtypes = [ctypes.POINTER(Uart), ctypes.c_char_p, ctypes.c_int,
                                    ctypes.c_uint32, ctypes.c_int, ctypes.c_int]
    lib.stbus_uart_close.argtypes = [ctypes.POINTER(Uart)]
    lib.stbus_transact.argtypes = [ctypes.POINTER(Uart), ctypes.c_char_p, ctypes.c_size_t,
                                   ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint32, ctypes.c_int,
                                   ctypes.POINTER(Hooks)]
    lib.stbus_begin.argtypes = [ctypes.POINTER(Uart), ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p,
                                ctypes.c_size_t, ctypes.c_uint32, ctypes.c_int, ctypes.POINTER(Pending),
                                ctypes.POINTER(Hooks)]
    lib.stbus_step.argtypes = [ctypes.POINTER(Uart), ctypes.POINTER(Pending), ctypes.c_uint32,
                               ctypes.POINTER(Hooks)]
    return lib


class Pending(ctypes.Structure):
    _fields_ = [("rx", ctypes.c_void_p), ("rx_max", ctypes.c_size_t), ("got", ctypes.c_size_t),
                ("skip", ctypes.c_size_t), ("t0", ctypes.c_uint64), ("timeout_us", ctypes.c_uint32),
                ("tx", ctypes.c_void_p), ("tx_len", ctypes.c_size_t)]


class Servo(threading.Thread):
    """Reads requests on the pty master and answers with reply(request) -> bytes."""

    def __init__(self, master, reply):
        super().__init__(daemon=True)
        self.master, self.reply, self.stop, self.seen = master, reply, threading.Event(), []

    def run(self):
        while not self.stop.is_set():
            if not select.select([self.master], [], [], 0.02)[0]:
                continue
            try:
                req = os.read(self.master, 512)
            except OSError:
                return
            self.seen.append(req)
            out = self.reply(req)
            if out:
                os.write(self.master, out)


@pytest.fixture
def pty_bus(lib):
    opened = []

    def start(reply, baud=1000000):
        master, slave = os.openpty()
        tty.setraw(master)
        u = Uart()
        assert lib.stbus_uart_open(ctypes.byref(u), os.ttyname(slave).encode(), -1, baud, -1, -1) == 0
        servo = Servo(master, reply)
        servo.start()
        opened.append((master, slave, u, servo))
        return u, servo, master

    yield start
    for master, slave, u, servo in opened:
        servo.stop.set()
        servo.join()
        lib.stbus_uart_close(ctypes.byref(u))
        os.close(slave)
        try:
            os.close(master)
        except OSError:
            pass  # a test closed it


PING1 = ref_packet(1, 1, b"")
ACK1 = ref_packet(1, 0, b"")


def transact(lib, u, tx, n, timeout_us=2000000, echo=0, hooks=None, rxlen=64):
    # 2 s by default: a whole reply ends the call, so only a failure waits it
    # out, and the servo thread may be slow to run on a loaded host.
    rx = ctypes.create_string_buffer(rxlen)
    r = lib.stbus_transact(ctypes.byref(u), tx, len(tx), rx, n, timeout_us, echo,
                           ctypes.byref(hooks) if hooks else None)
    return r, rx.raw[:max(r, 0)]


def test_ping_round_trip(lib, pty_bus):
    u, servo, _ = pty_bus(lambda req: ACK1 if req == PING1 else b"")
    assert transact(lib, u, PING1, 6) == (6, ACK1)
    assert servo.seen == [PING1]


def test_returns_as_soon_as_n_bytes_arrived(lib, pty_bus):
    u, _, _ = pty_bus(lambda req: ACK1)
    t = time.monotonic()
    assert transact(lib, u, PING1, 6, timeout_us=10000000)[0] == 6
    assert time.monotonic() - t < 5.0  # on the bytes, well before the timeout (a loaded host is slow to reply)


@pytest.mark.serial("it times the 50 ms bus timeout: parallel tests' load stretches it (conftest.py)")
def test_timeout_without_reply(lib, pty_bus):
    u, _, _ = pty_bus(lambda req: b"")
    t = time.monotonic()
    assert transact(lib, u, PING1, 6, timeout_us=50000) == (0, b"")
    assert 0.045 <= time.monotonic() - t < 0.5


def test_partial_reply_after_timeout(lib, pty_bus):
    u, _, _ = pty_bus(lambda req: ACK1)  # a thread of this process: a loaded host may be slow to run it
    assert transact(lib, u, PING1, 16, timeout_us=500000) == (6, ACK1)


def test_echo_bytes_dropped(lib, pty_bus):
    u, _, _ = pty_bus(lambda req: req + ACK1)  # a half-duplex line hears itself
    assert transact(lib, u, PING1, 6, echo=1) == (6, ACK1)
    assert transact(lib, u, PING1, 6, echo=0) == (6, PING1)


def test_missing_echo_means_no_reply(lib, pty_bus):
    u, _, _ = pty_bus(lambda req: req[:3])
    assert transact(lib, u, PING1, 6, timeout_us=30000, echo=1) == (0, b"")


def test_an_echo_that_is_not_the_request_means_no_reply(lib, pty_bus):
    # A late echo of the previous request (a slow host adapter) is not this one's:
    # reading on would take this request's own echo as the reply.
    ping2 = ref_packet(2, 1, b"")
    u, _, _ = pty_bus(lambda req: ping2 + req)
    assert transact(lib, u, PING1, 6, echo=1) == (0, b"")
    assert stepped(lib, u, PING1, 6, 200000, echo=1)[:2] == (1, b"")


def test_stale_input_flushed_before_request(lib, pty_bus):
    u, _, master = pty_bus(lambda req: ACK1)
    os.write(master, b"\xff\xff\x02\x02\x00\xfb")  # a late reply from an earlier request
    assert select.select([u.handle], [], [], 5)[0]  # arrived (the pty hands it over later on a loaded host)
    assert transact(lib, u, PING1, 6) == (6, ACK1)


def test_write_only(lib, pty_bus):
    u, servo, _ = pty_bus(lambda req: b"")
    action = ref_packet(0xFE, 5, b"")
    assert transact(lib, u, action, 0) == (0, b"")
    deadline = time.monotonic() + 1
    while not servo.seen and time.monotonic() < deadline:
        time.sleep(0.01)
    assert servo.seen == [action]


def test_hooks_wrap_every_wait(lib, pty_bus):
    u, _, _ = pty_bus(lambda req: b"")
    calls = []
    hooks = Hooks(HOOK(lambda ctx: calls.append("begin")), HOOK(lambda ctx: calls.append("end")), None)
    assert transact(lib, u, PING1, 6, timeout_us=65000, hooks=hooks)[0] == 0
    # flush+write, then reads in slices of at most 20 ms: strictly alternating
    assert calls[::2] == ["begin"] * (len(calls) // 2) and calls[1::2] == ["end"] * (len(calls) // 2)
    assert len(calls) >= 2 * 2  # the write, then at least one read slice


def test_hung_up_line_is_an_error(lib, pty_bus):
    u, servo, master = pty_bus(lambda req: b"")
    servo.stop.set()
    servo.join()
    os.close(master)
    assert transact(lib, u, PING1, 6, timeout_us=50000)[0] == -errno.EIO


def test_closed_and_bad_opens(lib, tmp_path):
    u = Uart(-1, 0)
    assert transact(lib, u, PING1, 6)[0] == -errno.EBADF
    assert lib.stbus_uart_open(ctypes.byref(u), str(tmp_path / "none").encode(), -1, 1000000, -1, -1) == errno.ENOENT
    assert lib.stbus_uart_open(ctypes.byref(u), b"/dev/null", -1, 1000000, -1, -1) == errno.ENOTTY
    master, slave = os.openpty()
    try:
        assert lib.stbus_uart_open(ctypes.byref(u), os.ttyname(slave).encode(), -1, 12345, -1, -1) == errno.EINVAL
        assert u.handle == -1
    finally:
        os.close(master)
        os.close(slave)


def stepped(lib, u, tx, n, timeout_us, echo=0, slice_us=2000, steps=None):
    # begin + steps -> (result, reply, how many steps said "still due", longest step in s);
    # each step's wall time is appended to steps when a list is given
    rx = ctypes.create_string_buffer(64)
    p = Pending()
    assert lib.stbus_begin(ctypes.byref(u), tx, len(tx), rx, n, timeout_us, echo, ctypes.byref(p), None) == 0
    waits, longest = 0, 0.0
    while True:
        t = time.monotonic()
        r = lib.stbus_step(ctypes.byref(u), ctypes.byref(p), slice_us, None)
        d = time.monotonic() - t
        longest = max(longest, d)
        if steps is not None:
            steps.append(d)
        if r != 0:
            return r, rx.raw[:p.got], waits, longest
        waits += 1


@pytest.mark.serial("it times 2 ms steps: parallel tests' load stretches them (conftest.py)")
def test_steps_never_hold_the_caller_longer_than_a_slice(lib, pty_bus):
    # A silent servo's 240 ms timeout is spent in 2 ms steps: the caller (the
    # event loop) runs between them. A step that waited out the timeout in one
    # call would take 240 ms; a loaded host may deschedule a step for tens of
    # ms, so the bound on the longest is half the timeout and the typical step
    # (the median) must be a slice.
    u, _, _ = pty_bus(lambda req: b"")
    steps = []
    r, reply, waits, longest = stepped(lib, u, PING1, 6, 240000, steps=steps)
    assert (r, reply) == (1, b"")
    assert waits >= 20
    assert longest < 0.12, longest
    steps.sort()
    assert steps[len(steps) // 2] < 0.006, steps


def test_a_late_reply_arrives_over_steps(lib, pty_bus):
    def late(req):
        time.sleep(0.2)  # 100 slices: at least 5 of them even when a loaded host stretches each
        return req + ACK1

    u, _, _ = pty_bus(late)
    r, reply, waits, longest = stepped(lib, u, PING1, 6, 2000000, echo=1)
    assert (r, reply) == (1, ACK1)
    assert waits >= 5
    r, reply, waits, longest = stepped(lib, u, PING1, 6, 2000000, echo=1, slice_us=0)  # pure polls
    assert (r, reply) == (1, ACK1)


def test_a_missing_echo_over_steps_is_no_reply(lib, pty_bus):
    u, _, _ = pty_bus(lambda req: req[:3])
    assert stepped(lib, u, PING1, 6, 30000, echo=1)[:2] == (1, b"")
