# The hardware layer: the only code that touches machine, network, bluetooth,
# esp32 or the C module. This face is Board, the base of both boards: what a
# board is (plain attributes it may set) and what a board without a part
# does (the methods below). Parts:
#   interface.py  every member the application uses of a board, as code: the
#                 methods each board implements itself, on top of Board (read
#                 by the tests and the docs; no board loads it)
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

    # --- outputs and buses ------------------------------------------------------
    def st_codec(self):
        # -> the ST3215 packet codec of the C module, or None: the Python one
        return None

    def c_bridge(self, bus, kind, host, baud, echo):
        # -> the servo-bus bridge in C (.end(), .stop(), .counts()), or None:
        #    the Python twin runs (st3215/bridge.py)
        return None

    def console_baud(self, baud):
        # the console's UART at the bridge's rate (0: back to the REPL's)
        return None

    # --- the rest of the board ----------------------------------------------------
    def console(self):
        # -> the serial console: .interactive, .getc(), .write(b); or None
        return None

    # The app partitions, for firmware updates (ota_firmware.py, ota_status.py),
    # each named by its label ("ota_0", "ota_1"); OSError is the port's.
    def app_partitions(self):
        # -> (running, boot, next update) labels, next None with one app
        #    partition; None: the board has none (updates of the app only)
        return None

    def confirm_firmware(self):
        # the running firmware is kept (cancels the bootloader's rollback)
        return None
