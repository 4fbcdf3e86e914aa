# The app's wiring, run once per boot (a cold module, esp32motor.cold: loaded
# for each call, then released): building an App on its board (the settings,
# the board's configuration, the state, the command layer), starting its board
# parts and tasks, and the configuration the BOOT button is read with before
# an app starts. App (app.py) keeps what runs while the app does.
from . import console, radio
from .board import from_settings
from .commands import Commands
from .settings import Settings
from .state import DeviceState


def build(app, board, log):
    # App(board, log): the settings, the board's configuration, the state,
    # the command layer and the outputs.
    app.board = board
    app.log = log = console.Log(log)  # the console redraws its line around log lines
    app.settings = s = Settings(board.storage, log, board.factory_settings)
    try:
        cfg = from_settings(s, board.motor_mode)
    except (ValueError, TypeError) as e:  # e.g. a hand-edited "board" of the wrong shape
        from .board.overrides import fallback  # loaded on first use: rare

        cfg = fallback(s, board.motor_mode, log, e)
    app.cfg = cfg
    app.state = st = DeviceState(cfg.motor_ids)
    st.log = log
    st.radio_mode = s.get("radio_mode")
    # the app is the command layer's motors (apply) and servo (set_angle)
    app.bank = board.motor_bank(cfg)  # hw motor bank: apply(levels), enable(on), deinit()
    app.servo_out = board.servo_output(cfg)  # hw servo output: pulse_us(us), 0 releases
    app.commands = c = Commands(st, cfg, app, app, s, log)
    c.reboot_hook = app.request_reboot
    c.ticks = board.ticks_ms
    c.last_control_ms = board.ticks_ms()
    c.guard = app.guard
    if cfg.has_battery:
        # loaded on first use: only boards with a battery sensor cut off
        from .battery.monitor import check

        app.cutoff = check


def start(app):
    # App.run's first step: the boot log's first line, the board parts, every task.
    app.log(app.commands.version())
    spawn = app.spawn
    spawn(console.run, app)
    init_i2c(app)
    init_st(app)
    if app.cfg.has_battery:  # no task that would end at once
        if app.i2c is not None:
            app.waiting.append("battery")
        spawn(app.battery_task)
    spawn(app.safety_task)
    boot = app.boot
    if boot is not None:
        spawn(app.boot_ok)
        if "trial" in boot.rec or "fw_rollback" in boot.rec:
            # loaded on first use: an update on probation, or one that failed
            from .ota import status as ota

            if ota.firmware_rollback(app):
                app.stop("reboot")
            elif "trial" in boot.rec:
                app.state.probation = True
                spawn(ota.probation, app)
    s = app.settings.get("watchdog_s")
    if s:
        # loaded on first use: the watchdog is off unless set
        from .safety.watchdog import arm

        arm(app, s)
    if app.display is not None:
        from . import display

        spawn(display.run, app)
    spawn(radio.run, app)


def init_i2c(app):
    try:
        app.i2c = app.board.i2c(app.cfg)
        app.display = app.board.display(app.cfg, app.i2c)
    except OSError as e:
        app.log("i2c: unavailable (%s)" % e)
    if app.display is None:
        app.log("display: no SSD1306 found, running without it")


def init_st(app):
    # ST3215 bus: the C module or its Python twin (logged once, in /state).
    try:
        bus, impl = app.board.st_bus(app.cfg)
    except (OSError, ValueError) as e:
        app.log("st3215: bus unavailable (%s)" % e)
        return
    from .st3215.driver import Driver

    app.st_bus = bus
    c = app.commands
    # the C module's codec, or None: the Python one
    codec = app.board.st_codec()
    c.st = Driver(bus, app.log, codec)
    st = app.state
    st.st_impl = impl
    st.st_codec = "python" if codec is None else "c"
    st.st_errors = c.st.stats
    app.log("st3215: %s bus" % ("C module" if impl == "c" else "Python"))
    app.waiting.append("st")
    app.spawn(c.st_service, app.board.sleep_ms, app.booted)


def boot_config(board):
    # The stored configuration (its boot_pin), else the defaults, since a
    # broken store must not keep the board from reaching safe mode.
    try:
        return from_settings(Settings(board.storage, _quiet, board.factory_settings), board.motor_mode)
    except Exception:
        from .board import BoardConfig

        return BoardConfig()


def _quiet(*args):
    pass  # the app's own read of the store reports what is wrong with it
