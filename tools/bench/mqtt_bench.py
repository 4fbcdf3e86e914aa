# MQTT command -> PWM write: a paho client publishes set/motor/a through a
# mosquitto on loopback to the app on the simulated board (in-process, so
# the moment the motor bank writes the pins is seen), against the same
# command as GET /motor/a/<power> from a client on the same machine.
import asyncio
import http.client
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

from common import ROOT, Row, free_port, percentile

sys.path.insert(0, os.path.join(ROOT, "lib"))
sys.path.insert(0, os.path.join(ROOT, "tools"))

from esp32motor.app import App  # noqa: E402
from esp32motor.settings import Settings  # noqa: E402
from simulator.board import SimBoard  # noqa: E402

SECTION = "mqtt"
notes = []


class _Board(SimBoard):
    # Sets `hit` when a motor-bank write puts `want` on motor A's PWM pin.
    want = None
    hit = None

    def motor_bank(self, cfg):
        bank = SimBoard.motor_bank(self, cfg)
        apply = bank.apply

        def timed(levels):
            apply(levels)
            if self.want is not None and levels[0][0] == self.want:
                self.hit = time.perf_counter()

        bank.apply = timed
        return bank


def _broker(folder):
    exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    if not os.path.exists(exe):
        raise RuntimeError("mosquitto is not installed")
    port = free_port()
    conf = os.path.join(folder, "mosquitto.conf")
    with open(conf, "w") as f:
        f.write("listener %d 127.0.0.1\npersistence false\nallow_anonymous true\n" % port)
    p = subprocess.Popen([exe, "-c", conf], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return p, port


def _wait(cond, timeout=20):
    end = time.time() + timeout
    while not cond():
        if time.time() > end:
            raise RuntimeError("timed out")
        time.sleep(0.0002)


def _latencies(board, n, send, timeout=20):
    # n commands alternating between two powers; the time from send() to the pins.
    out = []
    for i in range(n):
        power = 37 if i % 2 else 63
        board.hit = None
        board.want = power * 65535 // 100
        t0 = time.perf_counter()
        send(power)
        _wait(lambda: board.hit is not None, timeout)
        out.append((board.hit - t0) * 1000)
    return sorted(out)


def run(quick=False):
    import paho.mqtt.client as paho

    folder = tempfile.mkdtemp(prefix="bench-mqtt-")
    broker, port = _broker(folder)
    board = _Board(folder, http_port=free_port())
    board.factory_settings = {"radio_mode": "wifi", "wifi_ssid": "simulated"}
    Settings(folder).update({"mqtt_host": "127.0.0.1", "mqtt_port": port, "mqtt_base": "bench",
                             "mqtt_discovery": False})
    lines = []
    app = App(board, log=lines.append)
    loop = []

    def serve():
        async def main():
            loop.append(asyncio.get_running_loop())
            await app.run()

        try:
            asyncio.run(main())
        finally:
            app.shutdown()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    c = paho.Client(paho.CallbackAPIVersion.VERSION2)
    try:
        _wait(lambda: any("mqtt: connected" in ln for ln in lines))
        c.connect("127.0.0.1", port)
        c.loop_start()
        # "connected" is logged before the board's subscription reaches the
        # broker: a command sent meanwhile is dropped (QoS 0), and a loaded
        # host widens that window; one command is resent until it lands.
        end = time.time() + 20
        while True:
            try:
                _latencies(board, 1, lambda p: c.publish("bench/set/motor/a", str(p)), 1)
                break
            except RuntimeError:
                if time.time() > end:
                    raise
        n = 20 if quick else 400
        mqtt = _latencies(board, n, lambda p: c.publish("bench/set/motor/a", str(p)))
        h = http.client.HTTPConnection("127.0.0.1", board.http_port, timeout=10)

        def get(p):
            h.request("GET", "/motor/a/%d" % p)
            h.getresponse().read()

        web = _latencies(board, n, get)
        h.close()
    finally:
        c.loop_stop()
        c.disconnect()
        if loop:
            loop[0].call_soon_threadsafe(app.stop, "shutdown")
        t.join(10)
        broker.terminate()
        broker.wait(10)
        shutil.rmtree(folder, ignore_errors=True)
    notes.append("mqtt: %d commands each way; the HTTP figure is request -> pins, before its answer is read" % n)
    return [
        Row(SECTION, "set/motor -> PWM p50", percentile(mqtt, 0.5), "ms", "GET /motor -> PWM p50", percentile(web, 0.5)),
        Row(SECTION, "set/motor -> PWM p99", percentile(mqtt, 0.99), "ms", "GET /motor -> PWM p99", percentile(web, 0.99)),
    ]
