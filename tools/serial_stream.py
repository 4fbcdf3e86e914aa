# Host adapter: a pyserial port (or URL such as rfc2217:// or socket://) as the
# UART-like stream the ST3215 bus twin reads: write, flush, any, readinto.
import serial


class SerialStream:
    def __init__(self, ser):
        self.ser = ser

    def __repr__(self):
        return "SerialStream(%r)" % self.ser.port

    def write(self, buf):
        return self.ser.write(bytes(buf))

    def flush(self):
        self.ser.flush()  # returns once the bytes left (tcdrain)

    def any(self):
        return self.ser.in_waiting

    def readinto(self, buf):
        data = self.ser.read(len(buf))
        buf[: len(data)] = data
        return len(data)

    def close(self):
        self.ser.close()


def open_port(port, baudrate=1000000):
    return SerialStream(serial.serial_for_url(port, baudrate=baudrate, timeout=0))
