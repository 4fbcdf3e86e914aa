# The console's `help` and its texts, loaded with the first `help` typed.
from ..errors import CommandError
from .table import ORDER, _n, entry

# "name|help" in the order help lists them; for "st", its usages (st.USAGE) line by line.
# One text, not a tuple of pairs: each object costs heap.
_TEXT = """help|list the commands
status|radio, IP, motors, servo, battery, ST
wifi|save WiFi; no password: open network
wifi-forget|erase the stored WiFi credentials
wi|store WiFi boot mode and reboot
ble|store BLE boot mode and reboot
m|set all motors (-100..100)
ma|set motor A
mb|set motor B
mc|set motor C (four_motor)
md|set motor D (four_motor)
servo|set the PWM servo (0..180)
battery|battery voltage and percentage
config|motor configuration of this build
st list|rescan ids 1-20, print the ids
st scan [<from> <to>]|rescan an id range (default 1-20)
st all <id>=<pos> ... [speed <s>] [acc <a>]|move discovered servos together
st torque <0|1>|torque off/on for all discovered
st telemetry [<hz>|off] [ids <id>,...|all]|state of servos at a rate (SYNC_READ)
st <id> pos <v> [speed <s>] [acc <a>]|move one servo (0-4095)
st <id> torque <0|1>|torque off/on for one servo
st <id> setid <new>|change a servo's id, then rescan
st <id> ping|ping one servo
st <id> state|position, load, voltage, temperature
bridge|servo bus to USB: the board as a bus adapter
get|show the settings (secrets masked)
set|change a setting (no value: empty)
reboot|restart the firmware
factory-reset|every setting to its default (asks first)
version|the firmware version
ota|update status; rollback: back to before the last update"""


def run(app, name, args):
    # help: every command; help <name>: that one.
    _n(args, 0, 1)
    one = args[0] if args else None
    if one and entry(one) is None:
        raise CommandError("unknown command '%s'" % one)
    out = [] if one else ["commands:"]
    rows = _TEXT.split("\n")
    for n in ORDER:
        rows.append(n + "|")
    for row in rows:
        u, t = row.rsplit("|", 1)
        n = u.split()[0]
        if one and n != one:
            continue
        if n == u:  # a command, not one of the st lines: its usage from the table
            e = entry(n)
            u = e[1]
            if len(e) > 2:  # add()ed
                t = e[2]
        elif one:
            out.append("%-38s %s" % (u, t))
            continue
        out.append(("%s  %s" if one else "  %-38s %s") % (u, t))
    return out
