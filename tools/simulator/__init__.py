# The simulated board and what runs the firmware on it (tools/sim.py, the
# tests and the benchmarks import these parts; this face imports nothing, so
# the MicroPython runs pay only for the parts they use):
#   board.py          SimBoard, the simulated peer of hw.device.Board
#   stbus_model.py    virtual ST3215 servos on a virtual bus (board.py, --servos)
#   flash.py          two simulated OTA partitions with esp32.Partition's API
#   console.py        the serial console on stdin/stdout or a pty (sim.py)
#   start.py          the board from sim.py's flags and the firmware's run loop
#   mpy.py            the entry under the MicroPython unix port (started by unix.py)
#   unix.py           CPython's launcher of that port (sim.py --runtime micropython)
#   ble_bumble.py     the ble face's table served through Bumble (CPython only)
#   serial_stream.py  a real serial port as the bus stream (--stbus, CPython only)
