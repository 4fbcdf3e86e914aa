# Host adapter: a pyserial port (or URL such as rfc2217:// or socket://) as the
# UART-like stream the ST3215 bus twin reads: write, flush, any, readinto.
# A port that disappears (a USB adapter unplugged, a tools/stbus_sim.py
# restarted) is reopened when it comes back: at most one attempt a second,
# one log line when it goes and one when it is back; meanwhile every call
# fails with OSError(EIO), which the driver answers as a bus error (502).
# Any failure of the port counts (OSError, SerialException, and termios.error
# from tcdrain on a pty whose other side is gone).
import errno
import time

import serial

_RETRY_S = 1.0


class SerialStream:
    def __init__(self, port, baudrate=1000000, log=print):
        self.port = port
        self.baudrate = baudrate
        self.log = log
        self.ser = self._open()  # absent at start: the caller's error, as before
        self._retry_at = 0.0

    def __repr__(self):
        return "SerialStream(%r)" % self.port

    def _open(self):
        return serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0)

    def _port(self):
        if self.ser is None:
            now = time.monotonic()
            if now < self._retry_at:
                raise OSError(errno.EIO, "ST3215 bus port %s is gone" % self.port)
            self._retry_at = now + _RETRY_S
            try:
                self.ser = self._open()
            except Exception:  # still absent
                raise OSError(errno.EIO, "ST3215 bus port %s is gone" % self.port) from None
            self.log("st3215: bus port %s is back" % self.port)
        return self.ser

    def _lost(self, e):
        if self.ser is not None:
            try:
                self.ser.close()
            except Exception:
                pass
            self.ser = None
            self._retry_at = time.monotonic() + _RETRY_S
            self.log("st3215: bus port %s lost (%s); reopening it once a second" % (self.port, e))
        raise OSError(errno.EIO, "ST3215 bus port %s is gone" % self.port) from None

    def write(self, buf):
        try:
            return self._port().write(bytes(buf))
        except Exception as e:
            self._lost(e)

    def flush(self):
        try:
            self._port().flush()  # returns once the bytes left (tcdrain)
        except Exception as e:
            self._lost(e)

    def any(self):
        try:
            return self._port().in_waiting
        except Exception as e:
            self._lost(e)

    def readinto(self, buf):
        try:
            data = self._port().read(len(buf))
        except Exception as e:
            self._lost(e)
        buf[: len(data)] = data
        return len(data)

    def close(self):
        if self.ser is not None:
            self.ser.close()
            self.ser = None


def open_port(port, baudrate=1000000, log=print):
    return SerialStream(port, baudrate, log)
