# The board interface as code: every member the application uses of a board.
# Board (the face) holds the plain attributes; the methods here are what each
# board implements (hw/device.py's Board and the simulator's SimBoard;
# tests/test_board_interface.py checks both against this class; "or None"
# is what a board without that part returns). No board loads this module: it
# lists, it does not run.
from . import Board


class Interface(Board):
    # --- time --------------------------------------------------------------
    def ticks_ms(self):
        # -> the clock every timeout uses (ms, wraps as time.ticks_ms)
        raise NotImplementedError

    async def sleep_ms(self, ms):
        # every wait of the app's tasks
        raise NotImplementedError

    # --- outputs and buses ------------------------------------------------------
    def motor_bank(self, cfg):
        # -> .count, .apply([(duty_u16, in1, in2), ...]), .enable(on) (TB6612
        #    STBY high = driver on), .deinit()
        raise NotImplementedError

    def servo_output(self, cfg):
        # -> .pulse_us(us) (0 releases the output), .deinit()
        raise NotImplementedError

    def i2c(self, cfg):
        # -> machine.I2C-like: readfrom_mem, writeto_mem, scan
        raise NotImplementedError

    def display(self, cfg, i2c):
        # -> framebuf-like (fill, text, show), or None when there is no display
        raise NotImplementedError

    def st_bus(self, cfg):
        # -> (bus, "c" | "python"): the ST3215 transport (stbus.Bus or st3215.bus.Bus)
        raise NotImplementedError

    def st_codec(self):
        # -> the ST3215 packet codec of the C module, or None: the Python one
        raise NotImplementedError

    def c_bridge(self, bus, kind, host, baud, echo):
        # -> the servo-bus bridge in C (.end(), .stop(), .counts()), or None:
        #    the Python twin runs (st3215/bridge.py)
        raise NotImplementedError

    def console_baud(self, baud):
        # the console's UART at the bridge's rate (0: back to the REPL's)
        raise NotImplementedError

    # --- radio -------------------------------------------------------------------
    def wlan(self):
        # -> network.WLAN(STA_IF)-like
        raise NotImplementedError

    def set_hostname(self, name):
        raise NotImplementedError

    def unique_id(self):
        # -> bytes no other board has, the same every boot (the MQTT client id)
        raise NotImplementedError

    def ble(self, binding):
        # -> the BLE binding that serves the ble face's table (.run(gatt)):
        #    binding(bluetooth.UUID) on the device, where binding is the front
        #    end's constructor handed in by the ble face (this layer imports
        #    nothing above it); the simulator's own (Bumble) elsewhere
        raise NotImplementedError

    # --- the rest of the board ----------------------------------------------------
    def boot_button(self, cfg):
        # -> True while the BOOT button (cfg.boot_pin) is held
        raise NotImplementedError

    def watchdog(self, seconds):
        # -> an armed watchdog: .feed()
        raise NotImplementedError

    def console(self):
        # -> the serial console: .interactive, .getc(), .write(b); or None
        raise NotImplementedError

    # The app partitions, for firmware updates (ota_firmware.py, ota_status.py),
    # each named by its label ("ota_0", "ota_1"); OSError is the port's.
    def app_partitions(self):
        # -> (running, boot, next update) labels, next None with one app
        #    partition; None: the board has none (updates of the app only)
        raise NotImplementedError

    def partition_size(self, label):
        # -> bytes
        raise NotImplementedError

    def write_block(self, label, block, buf):
        # 4 KiB block number `block`: erased, then written
        raise NotImplementedError

    def read_block(self, label, block, buf):
        raise NotImplementedError

    def set_boot(self, label):
        # the partition the next reset boots, on probation (OSError: not a valid image)
        raise NotImplementedError

    def confirm_firmware(self):
        # the running firmware is kept (cancels the bootloader's rollback)
        raise NotImplementedError

    def reset_cause(self):
        # -> "power", "hard", "watchdog", "soft", "deepsleep" or "other"
        raise NotImplementedError

    def reset(self):
        # reboot (the simulator restarts the app in-process, or its process
        # when an update changed the code)
        raise NotImplementedError
