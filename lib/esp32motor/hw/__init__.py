# The hardware layer: the only code that touches machine, network, bluetooth,
# esp32 or the C module. This face is Board, the base of both boards: what a
# board is, the plain attributes a board may set. Parts:
#   interface.py  every member the application uses of a board, as code: the
#                 methods each board implements (read by the tests and the
#                 docs; no board loads it, so the list costs no heap)
#   device.py     the ESP32's Board (main.py loads it; the simulator never does)
# The simulated board (simulator.board.SimBoard in tools/, host and VM only)
# is its peer. tests/test_board_interface.py checks that both provide every
# member of interface.Interface with the same signatures, and that the
# application uses no member it does not list.


class Board:
    # --- what a board is -------------------------------------------------
    storage = "/"         # folder of the settings store, the boot record and updates
    motor_mode = None     # the image's motor mode, None: board.default_mode()
    factory_settings = None  # {name: value}: settings a fresh store starts from (the simulator's)
    http_host = "0.0.0.0"  # where the REST API and the bridge's TCP port listen
    http_port = 80
    ws_idle_ms = None     # a WebSocket's idle limit, None: the firmware's (ws.IDLE_MS)
    leave_hint = None     # how to leave safe mode on this board, None: the REPL's way
    release_hint = None   # what to do about a BOOT button held at boot, None: release it
    app = None            # the App running on it (set by app.run; the simulator stops it)
