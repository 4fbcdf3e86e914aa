# Board configuration: motor mode, pins and addresses, in one place (core:
# imported by the app at boot). Part:
#   overrides.py  a board's pin and address overrides (the settings key
#                 "board"), loaded on first use: only a deployed board has them
# The motor mode comes from the build or deploy (the settings key
# "motor_mode", or a frozen `esp32motor_board` module), never from editing code.

class BoardConfig:
    # The defaults are class attributes; a board's overrides (the settings
    # key "board") become instance attributes (overrides.py).
    motor_freq = 20000   # Hz, above hearing
    servo_pin = 13
    servo_freq = 50
    servo_min_us = 500   # pulse at 0 degrees
    servo_max_us = 2500  # pulse at 180 degrees
    i2c_id = 0
    i2c_sda = 32
    i2c_scl = 33
    i2c_freq = 400000
    ina219_addr = 0x40
    oled_addr = 0x3C
    oled_width = 128
    oled_height = 64
    st_uart = 2
    st_tx = 18
    st_rx = 19
    st_baud = 1000000
    st_echo = False      # True on one-wire half-duplex wiring
    boot_pin = 0         # BOOT button, held at reset = safe mode

    def __init__(self, motor_mode="four_motor", **overrides):
        two = motor_mode == "two_motor"
        if not two and motor_mode != "four_motor":
            raise ValueError("motor_mode must be four_motor or two_motor")
        self.motor_mode = motor_mode
        self.has_battery = two  # the INA219 sits on two_motor boards
        # (pwm, in1, in2) per channel and the TB6612 STBY pin (-1: none).
        # two_motor follows the Waveshare General Driver for Robots
        # (TB6612); four_motor keeps A/B there and adds C/D.
        pins = ((25, 21, 17), (26, 22, 23), (27, 14, 15), (4, 16, 2))
        self.motor_pins = pins[:2] if two else pins
        self.stby_pin = 27 if two else -1
        self.motor_count = n = 2 if two else 4
        self.motor_ids = "abcd"[:n]
        if overrides:
            # loaded on first use: only a deployed board's "board" setting has them
            from .overrides import apply

            apply(self, overrides)


def default_mode():
    # A firmware image may freeze its own default (see firmware/boards/).
    try:
        from esp32motor_board import MOTOR_MODE

        return MOTOR_MODE
    except ImportError:
        return "four_motor"


def from_settings(settings, build_mode=None):
    # A deployed board's stored mode wins over the image's (or simulator's) default.
    mode = settings.get("motor_mode") or build_mode or default_mode()
    return BoardConfig(mode, **(settings.get("board") or {}))
