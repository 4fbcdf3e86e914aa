# INA219 bus voltage and a 3S LiPo percentage estimate.
from .compat import const

_REG_BUS = const(0x02)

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


def format_volts(mv):
    # "X.XX" as the seed's /battery shows it.
    cv = (mv + 5) // 10
    return "%d.%02d" % (cv // 100, cv % 100)
