# Feetech ST3215 / STS3215 bus servos: codec, bus transport (Python twin of the
# C module's stbus.Bus) and the async driver.
