# Telemetry of 16 servos (README "ST3215 bus servos", telemetry mode):
# - the driver's CPU per cycle (one SYNC_READ of the 15-byte state block, its
#   replies parsed and decoded) on recorded replies: in the MicroPython VM with
#   the Python codec, on CPython with the C core (gcc-built, through ctypes:
#   tools/stbus_ccodec.py) and with the Python codec; against the cycle's wire
#   time at 1 Mbaud;
# - the app's telemetry mode asked for 1000 Hz over a virtual bus that takes
#   the wire's time (10 us a byte, request and replies): achieved rate against
#   the wire's limit;
# - WebSocket command -> PWM duty on the simulated pins, p50/p99, with
#   telemetry off and at full rate (the app in-process, the WebSocket through
#   the server's handle_request, as in the soak).
import asyncio
import os
import sys
import time

import vm
from cases import N_SERVOS, STATE, cycle_time, no_yield
from common import ROOT, Row, percentile

sys.path.insert(0, os.path.join(ROOT, "lib"))
sys.path.insert(0, os.path.join(ROOT, "tools"))

SECTION = "telemetry"
WIRE_S = (7 + N_SERVOS + N_SERVOS * (6 + STATE)) * 10e-6  # one cycle at 1 Mbaud
notes = []


def c_codec():
    # The C core built by gcc (make c-lib), or None with the reason noted.
    import subprocess

    r = subprocess.run(["make", "--no-print-directory", "-f", "tests/c/c.mk", "c-lib"], cwd=ROOT,
                       capture_output=True, text=True)
    if r.returncode:
        notes.append("telemetry: no C codec rows (make c-lib failed: %s)" % r.stderr.strip()[-200:])
        return None
    import stbus_ccodec

    return stbus_ccodec.load()


def cpu_rows(seconds):
    from esp32motor.st3215.bus import Bus
    from esp32motor.st3215.driver import Driver
    from simulator.stbus_model import VirtualBus, VirtualStream

    rows = []
    real_sleep = asyncio.sleep
    codec = c_codec()
    try:
        no_yield(asyncio)  # the driver's yields become plain calls, as in the bus bench
        for name, cdc in (("C codec", codec), ("Python codec", None)):
            if name == "C codec" and cdc is None:
                continue
            t = asyncio.run(cycle_time(Driver, Bus, VirtualBus, VirtualStream, cdc, seconds))
            r = Row(SECTION, "driver CPU per 16-servo cycle, CPython, %s" % name, t * 1e6, "us",
                    "wire time of the cycle", WIRE_S * 1e6)
            rows.append(r.at_most(0.02 * WIRE_S * 1e6, "2% of wire") if cdc is not None else r)
    finally:
        asyncio.sleep = real_sleep
    try:
        res = vm.run("vm_telemetry.py", {"seconds": seconds}, [vm.compile_tree("mpy")])[0]
        rows.append(Row(SECTION, "driver CPU per 16-servo cycle, MicroPython VM, Python codec", res["cycle_s"] * 1e6,
                        "us", "wire time of the cycle", WIRE_S * 1e6))
    except RuntimeError as e:
        notes.append("telemetry: no VM row (%s)" % e)
    return rows, codec


def wire_timed(base):
    # A virtual bus whose replies become readable once the wire would have
    # carried the request and them (10 us a byte at 1 Mbaud).
    class Stream(base):
        ready = 0.0

        def write(self, buf):
            n = base.write(self, buf)
            self.ready = time.perf_counter() + (len(buf) + len(self._rx)) * 10e-6
            return n

        def any(self):
            return base.any(self) if time.perf_counter() >= self.ready else 0

    return Stream


async def _app_run(codec, telemetry_ms, commands):
    # The app on the simulated board with 16 servos over the wire-timed bus;
    # -> (achieved telemetry Hz, wire limit Hz, [WS command -> PWM seconds]).
    import tempfile

    from simulator import board as simboard
    import soak_app
    from simulator import stbus_model
    from esp32motor import http
    from esp32motor.app import App

    board = simboard.SimBoard(tempfile.mkdtemp(prefix="bench-tele-"), servos=tuple(range(1, N_SERVOS + 1)))
    board.factory_settings = {"radio_mode": "wifi", "wifi_ssid": "bench", "st_telemetry_ms": telemetry_ms}
    board.codec = codec
    real = stbus_model.VirtualStream
    stbus_model.VirtualStream = wire_timed(real)
    try:
        app = App(board, log=lambda *a: None)
        app.start_http = lambda: app.booted("radio")
        task = asyncio.create_task(app.run())
        for _ in range(500):
            await asyncio.sleep(0.01)
            if app.state.st_ids and (not telemetry_ms or app.state.st_telemetry):
                break
        api = http.create_app(app)
        conn = soak_app.Pipe(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                             b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
        server = asyncio.create_task(api.handle_request(conn, soak_app.Sink(lambda op, payload: None)))
        await asyncio.sleep(0.2)
        pwm = app.cfg.motor_pins[0][0]
        lat = []
        for k in range(commands):
            v = 10 + k % 80
            want = v * 65535 // 100
            t0 = time.perf_counter()
            conn.feed(soak_app.ws_frame('{"cmd": "motors", "a": %d}' % v))
            while board.pins.get(pwm, "duty_u16") != want:
                await asyncio.sleep(0)
            lat.append(time.perf_counter() - t0)
            await asyncio.sleep(0.01)
        for _ in range(300):  # the achieved rate is counted over a second
            if not telemetry_ms or app.state.st_hz:
                break
            await asyncio.sleep(0.01)
        poll = app.commands.st_poll()
        conn.close()
        app.stop("shutdown")
        await task
        server.cancel()
        app.shutdown()
        return poll["hz"], poll["max_hz"], lat
    finally:
        stbus_model.VirtualStream = real


def app_rows(codec, commands):
    rows = []
    _, _, base = asyncio.run(_app_run(codec, 0, commands))
    hz, wire_hz, lat = asyncio.run(_app_run(codec, 1, commands))
    where = "C codec" if codec is not None else "Python codec"
    rows.append(Row(SECTION, "telemetry mode at 1000 Hz asked, 16 servos, wire-timed bus, %s" % where, hz, "Hz",
                    "wire limit", wire_hz))
    base.sort()
    lat.sort()
    rows.append(Row(SECTION, "WS command -> PWM p50, telemetry at full rate", percentile(lat, 0.5) * 1e3, "ms",
                    "telemetry off p50", percentile(base, 0.5) * 1e3))
    r = Row(SECTION, "WS command -> PWM p99, telemetry at full rate", percentile(lat, 0.99) * 1e3, "ms",
            "telemetry off p99", percentile(base, 0.99) * 1e3)
    r.target = "<= 2x"
    r.met = r.ratio is not None and r.ratio <= 2
    rows.append(r)
    notes.append("telemetry: the in-process app over the Python bus twin, whose transaction waits out the"
                 " wire time in the event loop's thread (a command waits at most one telemetry transaction)")
    return rows


def run(quick=False, seconds=0.5):
    if quick:
        seconds = 0.02
    rows, codec = cpu_rows(seconds)
    return rows + app_rows(codec, 20 if quick else 200)
