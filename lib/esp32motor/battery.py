# Battery voltage as the API shows it. The INA219, the percentage curve and
# the low-battery cutoff are in battery_watch, which only boards with the
# sensor (two_motor) load.


def format_volts(mv):
    # "X.XX" as the seed's /battery shows it.
    cv = (mv + 5) // 10
    return "%d.%02d" % (cv // 100, cv % 100)
