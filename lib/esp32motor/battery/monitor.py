# The battery of boards with an INA219 (two_motor): bus voltage, a 3S LiPo
# percentage estimate, the battery task and the low-battery cutoff. Loaded on
# first use by the app's battery task and safety check; four_motor builds report
# zeroes and never load it.
from . import format_volts
from ..compat import const, ticks_diff
from ..errors import CommandError

_REG_BUS = const(0x02)
_PERIOD_MS = const(1000)
_LOW_FOR_MS = const(5000)     # below the threshold this long -> cutoff
_RECOVER_MV = const(300)      # back above threshold + this -> motors allowed

# Piecewise-linear 3S LiPo discharge curve, (mV, %) ascending.
# 9.0 V is empty, 12.6 V full; the seed's 11.72 V -> 57 % lies on it exactly.
CURVE = (
    (9000, 0),
    (10500, 5),
    (10800, 10),
    (11100, 25),
    (11400, 40),
    (11600, 51),
    (11800, 61),
    (12000, 75),
    (12300, 90),
    (12600, 100),
)


def percentage(mv):
    if mv <= CURVE[0][0]:
        return 0
    for i in range(1, len(CURVE)):
        m1, p1 = CURVE[i]
        if mv <= m1:
            m0, p0 = CURVE[i - 1]
            return p0 + (mv - m0) * (p1 - p0) // (m1 - m0)
    return 100


def bus_mv(raw):
    # Register 0x02: bits 15..3 are the voltage in 4 mV steps.
    return (raw >> 3) * 4


def read_mv(i2c, addr):
    b = i2c.readfrom_mem(addr, _REG_BUS, 2)
    return bus_mv((b[0] << 8) | b[1])


async def poll(app):
    # The battery task: the INA219 read every second into the state.
    st = app.state
    warned = False
    while True:
        try:
            mv = read_mv(app.i2c, app.cfg.ina219_addr)
        except OSError:
            mv = 0
            if not warned:
                app.log("battery: INA219 not answering")
                warned = True
        pct = percentage(mv) if mv else 0
        if mv != st.battery_mv or pct != st.battery_pct:
            st.battery_mv, st.battery_pct = mv, pct
            st.notify("battery")
        app.booted("battery")
        await app.board.sleep_ms(_PERIOD_MS)


def refuse(app):
    # App.guard while the cutoff is active: a non-zero motor command.
    th = app.settings.get("low_battery_mv")
    raise CommandError(
        "Battery low (%s V, cutoff %s V): motors stay off until it reads %s V"
        % (format_volts(app.state.battery_mv), format_volts(th), format_volts(th + _RECOVER_MV)),
        409,
    )


def _set_low(st, on):
    st.low_battery = on
    st.notify("battery")


def check(app, now):
    # App.check's cutoff: below low_battery_mv for 5 s stops the motors and
    # refuses them until the reading recovers.
    st = app.state
    th = app.settings.get("low_battery_mv")
    mv = st.battery_mv
    log = app.log
    if not app.cfg.has_battery or not th or not mv:
        # No cutoff: turned off, or no reading (INA219 absent).
        app.low_since = None
        if st.low_battery:
            _set_low(st, False)
        return
    if st.low_battery:
        if mv >= th + _RECOVER_MV:
            _set_low(st, False)
            log("battery: %s V, motors allowed again" % format_volts(mv))
        return
    since = app.low_since
    if mv >= th:
        app.low_since = None
    elif since is None:
        app.low_since = now
    elif ticks_diff(now, since) >= _LOW_FOR_MS:
        app.low_since = None
        _set_low(st, True)
        log("battery: %s V below %s V for 5 s" % (format_volts(mv), format_volts(th)))
        app.commands.stop_motors("low battery")
