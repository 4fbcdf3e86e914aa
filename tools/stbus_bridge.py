#!/usr/bin/env python3
# The C bridge (firmware/cmodules/stbus: stbus_bridge.c over the POSIX back end) on
# the host: a pty (what a board's USB serial port is to a PC) or a TCP port bridged to
# a servo bus (a USB adapter, or tools/stbus_sim.py's pty). The forwarding runs in C
# threads; Python only sets up the ends and accepts TCP clients. Needs `make c-lib`.
#
#   tools/stbus_bridge.py --bus ./stbus --pty ./ttyBRIDGE
#   tools/stbus_bridge.py --bus ./stbus --tcp 3333      (127.0.0.1; one client at a time)
import argparse
import ctypes
import os
import select
import signal
import socket
import sys
import time
import tty

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIB = os.path.join(ROOT, "build", "c", "libstbus_host.so")

ENDS = {0: "running", 1: "stopped", 2: "host closed", 3: "break", 4: "host error", 5: "bus error"}
BUSY = b"bridge: busy, one client at a time\r\n"


class Uart(ctypes.Structure):
    _fields_ = [("handle", ctypes.c_int), ("baud", ctypes.c_uint32)]


class End(ctypes.Structure):
    _fields_ = [("read_some", ctypes.c_void_p), ("send", ctypes.c_void_p), ("ctx", ctypes.c_void_p)]


class Bridge(ctypes.Structure):
    _fields_ = [("host", End), ("bus", End), ("stop", ctypes.c_int), ("end", ctypes.c_int),
                ("running", ctypes.c_int), ("err", ctypes.c_int), ("echo", ctypes.c_uint8),
                ("echo_pending", ctypes.c_uint32), ("to_bus", ctypes.c_uint32),
                ("to_host", ctypes.c_uint32), ("echo_dropped", ctypes.c_uint32)]


def load(path=LIB):
    lib = ctypes.CDLL(path)
    U, E, B = ctypes.POINTER(Uart), ctypes.POINTER(End), ctypes.POINTER(Bridge)
    lib.stbus_uart_open.argtypes = [U, ctypes.c_char_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int, ctypes.c_int]
    lib.stbus_uart_close.argtypes = [U]
    lib.stbus_end_uart.argtypes = [E, U]
    lib.stbus_bridge_init.argtypes = [B, E, E, ctypes.c_int]
    lib.stbus_bridge_start.argtypes = [B]
    lib.stbus_bridge_join.argtypes = [B]
    lib.stbus_bridge_stop.argtypes = [B]
    return lib


class Session:
    # One running C bridge between the descriptor `host_fd` and the open bus.
    def __init__(self, lib, bus, host_fd, echo=False):
        self.lib = lib
        self.host = Uart(host_fd, 0)
        self.he, self.be, self.b = End(), End(), Bridge()
        lib.stbus_end_uart(ctypes.byref(self.he), ctypes.byref(self.host))
        lib.stbus_end_uart(ctypes.byref(self.be), ctypes.byref(bus))
        lib.stbus_bridge_init(ctypes.byref(self.b), ctypes.byref(self.he), ctypes.byref(self.be), int(echo))
        err = lib.stbus_bridge_start(ctypes.byref(self.b))
        if err:
            raise OSError(err, os.strerror(err))

    @property
    def end(self):
        return ENDS.get(self.b.end, str(self.b.end))

    def running(self):
        return self.b.end == 0

    def join(self):
        self.lib.stbus_bridge_join(ctypes.byref(self.b))
        return self.end


def parse_args(argv=None):
    p = argparse.ArgumentParser(description="Bridge a pty or a TCP port to a servo bus, in C.")
    p.add_argument("--bus", required=True, help="serial device or pty of the servo bus")
    p.add_argument("--baud", type=int, default=1000000)
    p.add_argument("--echo", action="store_true", help="one-wire bus: drop the echo of what the host sent")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--pty", help="symlink to create, pointing at the host side's pty")
    g.add_argument("--tcp", type=int, help="TCP port to listen on (127.0.0.1)")
    p.add_argument("--lib", default=LIB, help="libstbus_host.so (make c-lib)")
    return p.parse_args(argv)


def serve_pty(lib, bus, link, echo, stop):
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    path = os.ttyname(slave)
    if os.path.islink(link):
        os.unlink(link)
    os.symlink(path, link)
    print(path, flush=True)
    # The slave stays open here, so a PC tool can close and reopen the port and
    # the bridge goes on, as a board's USB serial port does.
    s = Session(lib, bus, master, echo)
    try:
        while s.running() and not stop():
            time.sleep(0.05)
    finally:
        why = s.join()
        if os.path.islink(link) and os.readlink(link) == path:
            os.unlink(link)
        os.close(slave)
        os.close(master)
    return why


def serve_tcp(lib, bus, port, echo, stop, log):
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", port))
    srv.listen(2)
    print(srv.getsockname()[1], flush=True)
    cur = conn = None
    try:
        while not stop():
            if cur is not None and not cur.running():
                log("stbus_bridge: client gone (%s), %d bytes to the bus, %d back" % (
                    cur.join(), cur.b.to_bus, cur.b.to_host))
                conn.close()
                cur = conn = None
            if not select.select([srv], [], [], 0.05)[0]:
                continue
            c, addr = srv.accept()
            if cur is not None:
                c.sendall(BUSY)  # one client at a time
                c.close()
                continue
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn = c
            cur = Session(lib, bus, c.fileno(), echo)
            log("stbus_bridge: client %s:%d" % addr)
    finally:
        if cur is not None:
            cur.join()
            conn.close()
        srv.close()


def main(argv=None):
    args = parse_args(argv)
    lib = load(args.lib)
    bus = Uart()
    err = lib.stbus_uart_open(ctypes.byref(bus), args.bus.encode(), -1, args.baud, -1, -1)
    if err:
        print("stbus_bridge: cannot open %s: %s" % (args.bus, os.strerror(err)), file=sys.stderr)
        return 2
    done = []
    signal.signal(signal.SIGTERM, lambda *a: done.append(1))
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    try:
        if args.pty:
            log("stbus_bridge: ended (%s)" % serve_pty(lib, bus, args.pty, args.echo, lambda: bool(done)))
        else:
            serve_tcp(lib, bus, args.tcp, args.echo, lambda: bool(done), log)
    except KeyboardInterrupt:
        pass
    finally:
        lib.stbus_uart_close(ctypes.byref(bus))
    return 0


if __name__ == "__main__":
    sys.exit(main())
