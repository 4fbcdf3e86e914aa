# The bridge's part of the command layer (README "Use the board as a servo
# adapter"): whether the servo bus may be bridged, and taking it. Loaded by
# each, through the Commands stubs (cold); handing the bus back is the face's
# Commands.bridge_end, which loads nothing. The forwarding itself is in
# esp32motor/bridge.py; servo commands are refused by Commands.st_driver
# while state.bridge is set.
from ..errors import CommandError
from . import number

# What Feetech's tools offer for the bus; the host picks one for the USB side.
BAUDS = (1000000, 500000, 250000, 115200, 76800, 57600, 38400, 19200, 9600)


def bridge_check(self, kind, baud=None):
    # -> the baud rate (USB side); refuses before anything changes.
    if self.st is None:
        raise CommandError("ST3215 bus is not available", 409)
    if self.state.bridge:
        raise CommandError("the servo bus is already bridged (%s)" % self.state.bridge, 409)
    if baud is None:
        return BAUDS[0]
    b = number(baud, "u32", 0, 4000000, "Baud rate")
    if b not in BAUDS:
        raise CommandError("Baud rate must be one of: %s" % ", ".join(str(x) for x in BAUDS))
    return b


async def bridge_begin(self, kind, baud=None):
    # kind "usb" or "tcp". Motors stop for USB (the console, and so the user's
    # way to stop them there, is gone); the servo bus is handed over once an
    # exchange in flight has finished, and the firmware's own (scan,
    # telemetry) wait until bridge_end.
    baud = bridge_check(self, kind, baud)
    st = self.state
    if kind == "usb":
        self.stop_motors("bridge usb")
    st.bridge = kind  # from here servo commands are refused
    st.notify("bridge")
    await self.st.lock.acquire()
    self.bridge_lock = True
    self.log("bridge: servo bus bridged to %s%s" % (kind, " at %d baud" % baud if kind == "usb" else ""))
    return baud

