# four_motor image: the project's manifest as it is (board.default_mode() is
# four_motor when no esp32motor_board module is frozen).
include("../../../manifest.py")
