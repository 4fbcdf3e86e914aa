# A board's pin and address overrides (the settings key "board"), checked,
# and what the app does when they are wrong. Loaded on first use.
from . import BoardConfig, default_mode


def apply(cfg, overrides):
    # Every name BoardConfig has a default for (its public class attributes),
    # the motor pins (one triple per motor) and the STBY pin.
    rest = dict(overrides)
    if "motor_pins" in rest:
        pins = tuple(tuple(p) for p in rest.pop("motor_pins"))
        if len(pins) != len(cfg.motor_pins):
            raise ValueError("motor_pins needs one (pwm, in1, in2) per motor")
        cfg.motor_pins = pins
    if "stby_pin" in rest:
        cfg.stby_pin = rest.pop("stby_pin")
    bad = [k for k in rest if k[:1] == "_" or not hasattr(BoardConfig, k)]
    if bad:
        raise ValueError("unknown board option " + ",".join(bad))
    for k, v in rest.items():
        setattr(cfg, k, v)


def fallback(settings, build_mode, log, error):
    # The app's answer to a "board" setting of the wrong shape (hand-edited):
    # the build's motor mode stays; only the pin overrides are dropped.
    log("board: invalid configuration (%s), using defaults" % error)
    return BoardConfig(settings.get("motor_mode") or build_mode or default_mode())
