# two_motor image: the project's manifest plus the generated esp32motor_board
# module (tools/frozen.py) that makes board.default_mode() answer two_motor.
include("../../../manifest.py")
module("esp32motor_board.py", base_path="../../../build/gen/two_motor")
