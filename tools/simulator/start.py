# The simulator's start, shared by both runtimes (tools/sim.py on CPython,
# simulator/mpy.py under the MicroPython unix port): the simulated board from
# the parsed flags, then the firmware's own run loop on it. Imported after
# ota.choose has chosen which app the package comes from.
from esp32motor import console
from .board import SimBoard


def boot_plan(folder):
    # What a boot would run now (appslot.plan): the boot record's module is
    # loaded for the read and released again, as a board's app does.
    from esp32motor import cold

    return cold("esp32motor.ota.appslot", "plan", folder)


def show_screen(app, args):
    # The console's `screen` (simulator only): the OLED as it is now.
    oled = app.board.oled
    if oled is None or app.display is None:
        return "screen: no display"
    return _drawn(app, oled)


async def _drawn(app, oled):
    await app.board.sleep_ms(300)  # the display task redraws a change within 250 ms
    return ["screen:"] + oled.render()


def make_board(args, board_class=SimBoard):
    # The state dir is ready (sim.py's prepare: factory reset, leaving safe mode).
    board = board_class(
        args.state_dir,
        motor_mode=args.motors + "_motor",
        wifi_fail=args.wifi_fail,
        battery_mv=args.battery_mv,
        http_port=args.http_port,
        servos=tuple(args.servos),
        stbus=args.stbus,
    )
    board.ble_transport = args.ble
    board.st_fault_rate = args.fault_rate
    board.stbus_timeout_ms = args.stbus_timeout_ms
    board.ws_idle_ms = args.ws_idle_ms  # None: the firmware's 30 s
    board.boot_held = args.hold_boot
    board.leave_hint = args.leave_hint
    board.release_hint = args.release_hint
    # Factory defaults of the simulated board: boot mode from --radio and a
    # station that has credentials, so `make sim` serves HTTP right away.
    board.factory_settings = {"radio_mode": args.radio, "wifi_ssid": "simulated"}
    board.app_flash()  # the simulated bootloader picks the app partition at power-on
    return board


def run(board, con, out, trial):
    # The firmware's loop (as main.py runs it: an update on probation that
    # crashes resets); Ctrl-C and SIGTERM end it with the motors off.
    from esp32motor import app, ota

    board.console_io = con
    if all(v[1] is not show_screen for v in console.OUTSIDE):  # the simulator's own verb, listed last by help
        console.OUTSIDE.append(("screen; show_screen; 0 0", show_screen, "the simulated OLED's screen (simulator only)"))

    def log(*a):
        print(*a, file=out)
        out.flush()

    board.log = log  # the board's own lines (an --stbus port lost and back) go with the app's

    rc = 0
    try:
        why = ota.guard(lambda: app.run(board, log=log), board.reset, trial, log)
        if why == "safe-mode":
            rc = 3  # nothing runs: a script sees it
        elif why == "terminated":
            print("simulator stopped, motors off", file=out)
            out.flush()
    except (KeyboardInterrupt, SystemExit):
        print("simulator stopped, motors off", file=out)
        out.flush()
    finally:
        if con is not None:
            con.close()
    return rc
