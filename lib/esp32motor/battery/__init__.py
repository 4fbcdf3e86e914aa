# Battery voltage as the API shows it (core: the command layer formats every
# reading with it). Part:
#   monitor.py  the INA219, the percentage curve, the battery task and the
#               low-battery cutoff, loaded on first use: only boards with the
#               sensor (two_motor) load it


def format_volts(mv):
    # "X.XX" as the seed's /battery shows it.
    cv = (mv + 5) // 10
    return "%d.%02d" % (cv // 100, cv % 100)
