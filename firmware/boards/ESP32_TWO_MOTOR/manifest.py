# two_motor image: the project's manifest plus the generated esp32motor_board
# package (tools/frozen.py) that makes board.default_mode() answer two_motor.
include("../../../manifest.py")
package("esp32motor_board", base_path="../../../build/gen/two_motor")
