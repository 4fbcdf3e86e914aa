# Feetech ST3215 / STS3215 bus servos. Parts (nothing here: each is imported
# by name, and a face's forwarding stubs load the rare ones):
#   protocol.py  the packet codec the driver builds and parses with (boot scan,
#                telemetry); its forwarding stubs load ops.py's builders
#   bus.py       the Python twin of the C module's stbus.Bus (hw/device.py, the simulator)
#   driver.py    the async driver the app runs (one transaction, scan, telemetry);
#                its forwarding stubs load ops.py (the st verbs' everyday
#                operations) and admin.py (setup: raw reads, calibration, mode
#                and id changes)
#   bridge.py    the Python twin of stbus.Bridge, loaded when a bridge starts
#   api.py       the whole codec as a public API, for hosts and tests only
