# The simulated board: a peer of hw.device.Board (both implement the board
# interface, esp32motor.hw.interface) that records every output (duty, direction,
# STBY, pulse width) so tests assert on pins, not on the model. Written in
# MicroPython-compatible Python: it also runs in the VM.
import asyncio

from esp32motor.hw import Board

try:
    from time import ticks_ms as _ticks_ms
except ImportError:
    import time as _time

    def _ticks_ms():
        return int(_time.monotonic() * 1000)


async def yield_now():
    # A zero-delay sleeper starves everything else on the VM's JS-driven loop;
    # a 1 ms sleep is fair there and harmless on CPython.
    await asyncio.sleep(0.001)


class Clock:
    # Real time by default; manual=True makes sleep_ms advance time instantly,
    # so timeouts (WiFi fallback, battery cutoff) are tested without waiting.
    def __init__(self, manual=False):
        self.manual = manual
        self.now = 0

    def ticks_ms(self):
        return self.now if self.manual else _ticks_ms()

    async def sleep_ms(self, ms):
        if self.manual:
            self.now += ms
            await yield_now()
        else:
            await asyncio.sleep(ms / 1000)


class Pins:
    # pin number -> {"value": 0/1} or {"freq": hz, "duty_u16": d} / {"pulse_us": us}
    def __init__(self):
        self.state = {}

    def set(self, pin, **kw):
        d = self.state.setdefault(pin, {})
        d.update(kw)

    def get(self, pin, key, default=None):
        return self.state.get(pin, {}).get(key, default)


class SimMotorBank:
    def __init__(self, cfg, pins):
        self.pins = pins
        self.channels = cfg.motor_pins
        self.stby = cfg.stby_pin
        self.count = len(self.channels)
        self.applied = 0  # number of apply() calls: one per multi-motor update
        for pwm, in1, in2 in self.channels:
            pins.set(pwm, freq=cfg.motor_freq, duty_u16=0)
            pins.set(in1, value=0)
            pins.set(in2, value=0)
        if self.stby >= 0:
            pins.set(self.stby, value=0)

    def apply(self, levels):
        # Straight into the record __init__ made: on a board these writes are
        # C calls, so the simulator should not add its own cost per command.
        st = self.pins.state
        for (pwm, in1, in2), (duty, a, b) in zip(self.channels, levels):
            st[in1]["value"] = a
            st[in2]["value"] = b
            st[pwm]["duty_u16"] = duty
        self.applied += 1

    def enable(self, on):
        if self.stby >= 0:
            self.pins.set(self.stby, value=1 if on else 0)

    def deinit(self):
        self.apply([(0, 0, 0)] * self.count)
        self.enable(False)

    def reading(self, i):
        # (duty_u16, in1, in2) of channel i as the pins show it
        pwm, in1, in2 = self.channels[i]
        p = self.pins
        return (p.get(pwm, "duty_u16"), p.get(in1, "value"), p.get(in2, "value"))


class SimServoOut:
    def __init__(self, cfg, pins):
        self.pin = cfg.servo_pin
        self.pins = pins
        pins.set(self.pin, freq=cfg.servo_freq, pulse_us=0)

    def pulse_us(self, us):
        self.pins.set(self.pin, pulse_us=us)

    def deinit(self):
        self.pulse_us(0)


class SimINA219:
    # Register map of the INA219; bus voltage in register 0x02, 4 mV LSB at bit 3.
    def __init__(self, mv=11720):
        self.mv = mv

    def read(self, reg, n):
        if reg == 0x02:
            raw = ((self.mv // 4) << 3) | 0x02  # CNVR set, OVF clear
        elif reg == 0x00:
            raw = 0x399F  # power-on configuration
        else:
            raw = 0
        return bytes(((raw >> 8) & 0xFF, raw & 0xFF))[:n]

    def write(self, reg, buf):
        pass


class SimOLED:
    # framebuf-like surface; `screen` holds the text rows of the last show().
    def __init__(self, width=128, height=64):
        self.width = width
        self.height = height
        self._rows = []
        self.screen = []
        self.shows = 0

    def read(self, reg, n):
        return bytes(n)

    def write(self, reg, buf):
        pass

    def fill(self, c):
        self._rows = []

    def text(self, s, x, y, c=1):
        self._rows.append((y, x, s))

    def show(self):
        self._rows.sort()
        self.screen = [s for y, x, s in self._rows]
        self.shown = list(self._rows)
        self.shows += 1

    shown = ()  # (y, x, text) of the last show()

    def render(self):
        # The last show() as the panel shows it: 8x8-pixel characters, so
        # 16 columns by 8 rows, in a frame.
        cols, rows = self.width // 8, self.height // 8
        grid = [[" "] * cols for _ in range(rows)]
        for y, x, text in self.shown:
            r = y // 8
            for i, ch in enumerate(text):
                c = x // 8 + i
                if 0 <= r < rows and 0 <= c < cols:
                    grid[r][c] = ch
        edge = "+" + "-" * cols + "+"
        return [edge] + ["|" + "".join(g) + "|" for g in grid] + [edge]


class SimI2C:
    def __init__(self, devices):
        self.devices = devices  # addr -> device with read(reg, n) / write(reg, buf)

    def scan(self):
        return sorted(self.devices)

    def _dev(self, addr):
        if addr not in self.devices:
            raise OSError(19)  # ENODEV, as machine.I2C reports a missing device
        return self.devices[addr]

    def readfrom_mem(self, addr, reg, n):
        return self._dev(addr).read(reg, n)

    def writeto_mem(self, addr, reg, buf):
        self._dev(addr).write(reg, buf)


class SimWLAN:
    # The network.WLAN(STA_IF) calls the firmware uses.
    STAT_IDLE = 0
    STAT_CONNECTING = 1
    STAT_GOT_IP = 1010

    def __init__(self, clock, fail=False, ip="127.0.0.1", connect_ms=300):
        self.clock = clock
        self.fail = fail
        self.ip = ip
        self.connect_ms = connect_ms
        self._active = False
        self._since = None
        self.ssid = None
        self.key = None
        self.dropped = False

    def active(self, on=None):
        if on is None:
            return self._active
        self._active = bool(on)
        if not on:
            self._since = None

    def connect(self, ssid, key=None):
        if not self._active:
            raise OSError("STA must be active")
        self.ssid, self.key = ssid, key
        self.dropped = False
        self._since = self.clock.ticks_ms()

    def disconnect(self):
        self._since = None

    def isconnected(self):
        if self.fail or self.dropped or self._since is None:
            return False
        return self.clock.ticks_ms() - self._since >= self.connect_ms

    def status(self, *a):
        if self.isconnected():
            return self.STAT_GOT_IP
        return self.STAT_CONNECTING if self._since is not None else self.STAT_IDLE

    def ifconfig(self):
        ip = self.ip if self.isconnected() else "0.0.0.0"
        return (ip, "255.255.255.0", "127.0.0.1", "127.0.0.1")

    def config(self, *a, **kw):
        return None


class SimWDT:
    def __init__(self, seconds):
        self.seconds = seconds
        self.feeds = 0

    def feed(self):
        self.feeds += 1


class SimUart0:
    # UART0 in memory for tests: feed() what a terminal would send, read
    # what the firmware wrote from `out`; close() is the end of input.
    def __init__(self, interactive=True):
        self.interactive = interactive
        self.out = bytearray()
        self._in = bytearray()
        self._closed = False

    def feed(self, data):
        self._in.extend(data)

    brk = False  # a break held on the line (tests set it; a pty cannot carry one)

    def break_held(self):
        return self.brk

    def close(self):
        self._closed = True

    def getc(self):
        if self._in:
            c = self._in[0]
            self._in = self._in[1:]
            return c
        return -1 if self._closed else None

    def write(self, data):
        self.out.extend(data)

    def take(self):
        # What was written since the last take(), as text.
        t = bytes(self.out).decode()
        self.out = bytearray()
        return t


class SimBoard(Board):
    def __init__(self, storage, motor_mode="four_motor", clock=None, wifi_fail=False,
                 battery_mv=11720, ina219=True, oled=True, http_port=8080, servos=(1, 2, 3), stbus=None):
        self.storage = storage
        self.motor_mode = motor_mode
        self.clock = clock or Clock()
        self.pins = Pins()
        self.ina219 = SimINA219(battery_mv) if ina219 else None
        self.oled = SimOLED() if oled else None
        self.wifi_fail = wifi_fail
        self.http_host = "127.0.0.1"
        self.http_port = http_port
        self.servo_ids = servos
        self.stbus_port = stbus
        self.stbus_timeout_ms = 50  # a reply on stbus_port (sim.py --stbus-timeout-ms)
        self.hostname = None
        self.resets = 0
        self.boot_held = False
        self.bank = None
        self.servo = None
        self.wlan_obj = None
        self.ble_transport = None  # --ble: a Bumble HCI transport name
        self.ble_link = None       # in-process Bumble LocalLink (tests join it)
        self.ble_binding = None

    def ticks_ms(self):
        return self.clock.ticks_ms()

    async def sleep_ms(self, ms):
        await self.clock.sleep_ms(ms)

    def motor_bank(self, cfg):
        self.bank = SimMotorBank(cfg, self.pins)
        return self.bank

    def servo_output(self, cfg):
        self.servo = SimServoOut(cfg, self.pins)
        return self.servo

    def i2c(self, cfg):
        devices = {}
        if self.ina219 and cfg.has_battery:  # the INA219 sits on two_motor boards
            devices[cfg.ina219_addr] = self.ina219
        if self.oled:
            devices[cfg.oled_addr] = self.oled
        return SimI2C(devices)

    def display(self, cfg, i2c):
        return self.oled if cfg.oled_addr in i2c.scan() else None

    def wlan(self):
        if self.wlan_obj is None:
            self.wlan_obj = SimWLAN(self.clock, self.wifi_fail)
        return self.wlan_obj

    def set_hostname(self, name):
        self.hostname = name

    def unique_id(self):
        # 6 bytes from the state folder's name (FNV-1a): simulators on their
        # own folders differ, and one keeps its id across restarts, as a MAC.
        h = 0x811C9DC5
        for c in str(self.storage).rstrip("/").encode():
            h = ((h ^ c) * 0x01000193) & 0xFFFFFFFF
        return bytes((0x5E, 0x1D, h >> 24, (h >> 16) & 255, (h >> 8) & 255, h & 255))

    def st_bus(self, cfg):
        # The ST3215 transport: the Python twin on in-process virtual servos,
        # or on a pyserial port (a USB bus-servo adapter, a tools/stbus_sim.py pty).
        from esp32motor.st3215.bus import Bus

        if self.stbus_port:
            from .serial_stream import open_port

            return Bus(open_port(self.stbus_port, cfg.st_baud, self.log), echo=cfg.st_echo,
                       timeout_us=self.stbus_timeout_ms * 1000), "python"
        from .stbus_model import VirtualBus, VirtualStream

        if self.stbus is None:  # the servos keep their state across app reboots
            self.stbus = VirtualBus(self.servo_ids, clock=self.clock.ticks_ms, fault_rate=self.st_fault_rate)
        self.stbus_stream = VirtualStream(self.stbus, echo=cfg.st_echo)
        # The virtual servos answer within write(); on a manual clock (tests)
        # a silent id is known at the first poll, so no real time is spent.
        us = 0 if self.clock.manual else 3000
        return Bus(self.stbus_stream, echo=cfg.st_echo, timeout_us=us), "python"

    def st_codec(self):
        # None: the driver's Python codec, as on stock MicroPython; a host tool
        # may set codec to the gcc-built C core (tools/stbus_ccodec.py).
        return self.codec

    codec = None
    stbus = None         # the in-process VirtualBus (tests reach the servos here)
    st_fault_rate = 0.0  # fraction of its replies dropped or corrupted
    stbus_stream = None

    def ble(self, binding):
        # Bumble serves the same GATT handlers on the host (ble_bumble.py)
        # instead of the device's aioble binding, which is not called here.
        from .ble_bumble import Binding

        self.ble_binding = Binding(self.ble_transport, self.ble_link)
        return self.ble_binding

    console_io = None  # the serial console: sim.py's stdin, a SimUart0, or none
    log = print  # where the board's own lines go (sim.py: the app's log)

    def c_bridge(self, bus, kind, host, baud, echo):
        return None  # the simulator's bridge is the Python twin, on the simulated bus

    def console_baud(self, baud):
        return None  # the simulated console has no line rate

    def console(self):
        return self.console_io

    def boot_button(self, cfg):
        return self.boot_held

    def watchdog(self, seconds):
        return SimWDT(seconds)

    def reset(self):
        self.resets += 1
        self.cause = "soft"  # machine.reset() reads back as a soft reset
        if self.on_reset is not None:  # sim.py: new code needs a new process
            self.on_reset()

    on_reset = None
    flash = None  # flash.SimFlash, made on first use

    def app_flash(self):
        # The simulated app partitions (flash.py); made at the first call,
        # when the simulated bootloader picks the partition that runs.
        if self.flash is None:
            from esp32motor import VERSION
            from .flash import SimFlash

            self.flash = SimFlash(self.storage, VERSION)  # ota_0 holds this app's image
            self.flash.boot()
        return self.flash

    # The app partitions, as hw/device.Board makes them of esp32.Partition:
    # the same calls on flash.py's Partition, which follows that API.
    def app_partitions(self):
        P = self.app_flash().Partition
        run = P(P.RUNNING)
        return run.info()[4], P(P.BOOT).info()[4], run.get_next_update().info()[4]

    def partition_size(self, label):
        return self.app_flash().Partition(label).info()[3]

    def write_block(self, label, block, buf):
        self.app_flash().Partition(label).writeblocks(block, buf)

    def read_block(self, label, block, buf):
        self.app_flash().Partition(label).readblocks(block, buf)

    def set_boot(self, label):
        self.app_flash().Partition(label).set_boot()

    def confirm_firmware(self):
        self.app_flash().Partition.mark_app_valid_cancel_rollback()

    cause = "power"  # what reset_cause() reports for the next boot
    leave_hint = "tools/sim.py --leave-safe-mode ..."
    release_hint = "tools/sim.py without --hold-boot"

    def reset_cause(self):
        return self.cause
