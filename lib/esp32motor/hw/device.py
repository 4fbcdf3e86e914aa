# The ESP32's Board (the interface and what each member does: hw/interface.py).
import asyncio

import machine

from ..compat import ticks_ms
from . import Board as BoardBase

try:
    import stbus as _c  # the C user module, when the firmware has it
except ImportError:
    _c = None

try:
    from esp32 import Partition  # the app partitions (firmware updates)
except ImportError:
    Partition = None


class _PwmBank:
    # machine.PWM fallback for stock MicroPython.
    def __init__(self, cfg):
        Pin = machine.Pin
        self._ch = []
        for pwm, in1, in2 in cfg.motor_pins:
            self._ch.append(
                (
                    machine.PWM(Pin(pwm), freq=cfg.motor_freq, duty_u16=0),
                    Pin(in1, Pin.OUT, value=0),
                    Pin(in2, Pin.OUT, value=0),
                )
            )
        self._stby = Pin(cfg.stby_pin, Pin.OUT, value=0) if cfg.stby_pin >= 0 else None
        self.count = len(self._ch)

    def apply(self, levels):
        for (pwm, a, b), (duty, in1, in2) in zip(self._ch, levels):
            a(in1)
            b(in2)
            pwm.duty_u16(duty)

    def enable(self, on):
        if self._stby:
            self._stby(1 if on else 0)

    def deinit(self):
        self.apply([(0, 0, 0)] * self.count)
        self.enable(False)


class _CBank:
    def __init__(self, cfg):
        self._m = _c.MotorPWM(cfg.motor_pins, freq=cfg.motor_freq, stby=cfg.stby_pin)
        self.count = len(cfg.motor_pins)
        self.apply = self._m.apply

    def enable(self, on):
        self._m.standby(not on)  # the C module's standby(True) turns the driver off

    def deinit(self):
        self._m.deinit()


class _ServoOut:
    def __init__(self, cfg):
        self._pin = cfg.servo_pin
        self._freq = cfg.servo_freq
        self._pwm = None

    def pulse_us(self, us):
        if us <= 0:
            self.deinit()
            return
        if self._pwm is None:
            self._pwm = machine.PWM(machine.Pin(self._pin), freq=self._freq, duty_ns=0)
        self._pwm.duty_ns(us * 1000)

    def deinit(self):
        if self._pwm is not None:
            self._pwm.deinit()
            self._pwm = None
            machine.Pin(self._pin, machine.Pin.OUT, value=0)


class _Uart0:
    # The serial console's bytes: UART0 through sys.stdin/stdout, shared
    # with the REPL. One byte at a time when poll says one is waiting, so the
    # loop never blocks; Ctrl-C stays the keyboard interrupt (it stops the
    # app and returns to the REPL, which is how mpremote takes over).
    interactive = True

    def __init__(self):
        import select
        import sys

        import micropython

        micropython.kbd_intr(3)
        self._in = getattr(sys.stdin, "buffer", sys.stdin)
        self._out = getattr(sys.stdout, "buffer", sys.stdout)
        self._poll = select.poll()
        self._poll.register(sys.stdin, select.POLLIN)
        self._b = bytearray(1)

    def getc(self):
        for _ in self._poll.ipoll(0):
            if self._in.readinto(self._b) == 1:
                return self._b[0]
        return None

    def write(self, data):
        self._out.write(data)


class Board(BoardBase):
    def __init__(self, storage="/"):
        self.storage = storage

    async def sleep_ms(self, ms):
        await asyncio.sleep_ms(ms)

    def motor_bank(self, cfg):
        return _CBank(cfg) if _c else _PwmBank(cfg)

    def servo_output(self, cfg):
        return _ServoOut(cfg)

    def i2c(self, cfg):
        return machine.I2C(
            cfg.i2c_id,
            sda=machine.Pin(cfg.i2c_sda),
            scl=machine.Pin(cfg.i2c_scl),
            freq=cfg.i2c_freq,
        )

    def display(self, cfg, i2c):
        if cfg.oled_addr not in i2c.scan():
            return None
        import ssd1306

        return ssd1306.SSD1306_I2C(cfg.oled_width, cfg.oled_height, i2c, cfg.oled_addr)

    def st_bus(self, cfg):
        if _c:
            bus = _c.Bus(cfg.st_uart, baudrate=cfg.st_baud, tx=cfg.st_tx, rx=cfg.st_rx, echo=cfg.st_echo)
            return bus, "c"
        from ..st3215.bus import Bus

        uart = machine.UART(cfg.st_uart, baudrate=cfg.st_baud, tx=cfg.st_tx, rx=cfg.st_rx, timeout=0, rxbuf=512)
        return Bus(uart, echo=cfg.st_echo), "python"

    def st_codec(self):
        # The ST3215 packet codec: the C module's when it has one, else None
        # (the driver's Python codec).
        return getattr(_c, "codec", None)

    def c_bridge(self, bus, kind, host, baud, echo):
        # The servo-bus bridge in C (a FreeRTOS task per direction, no VM in
        # the loop) when the firmware has the stbus module; None: the twin.
        b = getattr(_c, "Bridge", None)
        if b is None or not isinstance(bus, _c.Bus):
            return None
        if kind == "usb":
            return b(bus, uart=0, baudrate=baud, echo=echo)
        return b(bus, sock=host.s.fileno(), echo=echo)  # the client's socket

    def console_baud(self, baud):
        # The Python twin's USB side: UART0 at the host's rate; 0 restores the
        # REPL's. Ctrl-C is a servo byte meanwhile. (The C bridge sets both itself.)
        import micropython

        if getattr(_c, "Bridge", None):
            return
        machine.UART(0).init(baudrate=baud or 115200)
        micropython.kbd_intr(-1 if baud else 3)

    def wlan(self):
        import network

        return network.WLAN(network.STA_IF)

    def set_hostname(self, name):
        import network

        network.hostname(name)

    def unique_id(self):
        return machine.unique_id()  # the ESP32's base MAC: 6 bytes, fixed

    def ble(self, binding):
        # binding: the front end's constructor (esp32motor.ble.board_binding),
        # handed in so that this layer imports nothing above it.
        import bluetooth

        return binding(bluetooth.UUID)

    def boot_button(self, cfg):
        return machine.Pin(cfg.boot_pin, machine.Pin.IN, machine.Pin.PULL_UP).value() == 0

    def watchdog(self, seconds):
        return machine.WDT(timeout=seconds * 1000)

    def reset_cause(self):
        c = machine.reset_cause()
        for name, const in (("power", "PWRON_RESET"), ("hard", "HARD_RESET"), ("watchdog", "WDT_RESET"),
                            ("deepsleep", "DEEPSLEEP_RESET"), ("soft", "SOFT_RESET")):
            if c == getattr(machine, const, None):
                return name
        return "other"

    def reset(self):
        machine.reset()

    # The app partitions, for firmware updates (ota/firmware.py, ota/status.py):
    # the only calls into esp32.Partition, each partition named by its label
    # ("ota_0", "ota_1"). OSError is the port's (ESP-IDF's error, negated).
    def app_partitions(self):
        # -> (running, boot, next update) labels; next is None when the flash
        # has one app partition (a stock image); None off the esp32 port.
        if Partition is None:
            return None
        run = Partition(Partition.RUNNING)
        try:
            nxt = run.get_next_update().info()[4]
        except OSError:
            nxt = None
        return run.info()[4], Partition(Partition.BOOT).info()[4], nxt

    def partition_size(self, label):
        return Partition(label).info()[3]

    def write_block(self, label, block, buf):
        # 4 KiB block number `block` of the partition: erased, then written.
        Partition(label).writeblocks(block, buf)

    def read_block(self, label, block, buf):
        Partition(label).readblocks(block, buf)

    def set_boot(self, label):
        # The partition the next reset boots, on probation (ESP-IDF validates
        # the image first: OSError when it is not a bootable app).
        Partition(label).set_boot()

    def confirm_firmware(self):
        # The running firmware is kept: cancels the bootloader's rollback.
        # OSError(-261) from a bootloader built without rollback.
        if Partition is not None:
            Partition.mark_app_valid_cancel_rollback()

    def console(self):
        return _Uart0()

    def ticks_ms(self):
        return ticks_ms()
