# Feetech ST3215 / STS3215 bus servos. Parts (nothing here: each is imported
# by name, and a face's forwarding stubs load the rare ones):
#   protocol  the packet codec the driver builds and parses with (boot scan,
#             telemetry); its forwarding stubs load ops' builders
#   bus       the Python twin of the C module's stbus.Bus (hw/device.py, the simulator)
#   driver    the async driver the app runs (one transaction, scan, telemetry);
#             its forwarding stubs load ops (the st verbs' everyday operations)
#             and admin (setup: raw reads, calibration, mode and id changes)
#   bridge    the Python twin of stbus.Bridge, loaded when a bridge starts
#   api       the whole codec as a public API, for hosts and tests only
