# A real broker for the MQTT tests: Debian's mosquitto on a free loopback
# port with a config file of its own (no persistence, so a restart forgets
# every retained message), and a paho-mqtt client that records what it sees.
import getpass
import json
import os
import shutil
import subprocess
import threading
import time

import paho.mqtt.client as paho

from support.sim_proc import end_process, free_port, wait_port


def mosquitto_path():
    return shutil.which("mosquitto") or "/usr/sbin/mosquitto"


class Broker:
    def __init__(self, folder, users=None):
        # users: {name: password}; then anonymous clients are refused.
        self.port = free_port()
        self.folder = str(folder)
        os.makedirs(self.folder, exist_ok=True)
        self.conf = os.path.join(self.folder, "mosquitto.conf")
        # started as root, mosquitto would become user "mosquitto", who cannot
        # read a test's folder: it stays who started it
        lines = ["listener %d 127.0.0.1" % self.port, "persistence false", "user " + getpass.getuser()]
        if users:
            pw = os.path.join(self.folder, "passwords")
            open(pw, "w").close()
            for name, secret in users.items():
                subprocess.run(["mosquitto_passwd", "-b", pw, name, secret], check=True)
            lines += ["allow_anonymous false", "password_file " + pw]
        else:
            lines.append("allow_anonymous true")
        with open(self.conf, "w") as f:
            f.write("\n".join(lines) + "\n")
        self.p = None
        self.start()

    def start(self):
        log = open(os.path.join(self.folder, "mosquitto.log"), "ab")
        self.p = subprocess.Popen([mosquitto_path(), "-c", self.conf], stdout=log, stderr=log)
        log.close()
        wait_port(self.port, 10)

    def kill(self):
        self.p.kill()
        self.p.wait()

    def stop(self):
        end_process(self.p)


class Watcher:
    # A paho client subscribed to `topics`; every message kept in order as
    # (topic, payload text, retained).
    def __init__(self, broker, topics=("#",), client_id=None, user=None, password=None):
        self.msgs = []
        self._lock = threading.Lock()
        self._subscribed = threading.Event()
        c = self.c = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id=client_id or "")
        if user:
            c.username_pw_set(user, password)
        c.on_message = self._on_message
        c.on_subscribe = lambda *a: self._subscribed.set()
        c.on_connect = lambda cl, ud, flags, rc, props: [cl.subscribe(t) for t in topics]
        c.connect("127.0.0.1", broker.port, 30)
        c.loop_start()
        assert self._subscribed.wait(10), "no SUBACK from the broker"

    def _on_message(self, c, ud, m):
        with self._lock:
            self.msgs.append((m.topic, m.payload.decode("utf-8", "replace"), bool(m.retain)))

    def all(self):
        with self._lock:
            return list(self.msgs)

    def clear(self):
        with self._lock:
            self.msgs = []

    def wait(self, topic, pred=None, timeout=20, retained=None):
        # The payload of the first message on `topic` (matching pred) -> text.
        end = time.time() + timeout
        while time.time() < end:
            for t, p, r in self.all():
                if t == topic and (pred is None or pred(p)) and (retained is None or r == retained):
                    return p
            time.sleep(0.02)
        raise AssertionError("no message on %s; saw %s" % (topic, [m[:2] for m in self.all()][-20:]))

    def latest(self, topic):
        for t, p, r in reversed(self.all()):
            if t == topic:
                return p
        return None

    def send(self, topic, payload, retain=False):
        self.c.publish(topic, payload, 0, retain).wait_for_publish(10)

    def ask(self, base, verb, payload, timeout=10, **load):
        # One command -> its reply object (replies come in order); `load`
        # goes to json.loads (object_pairs_hook=list: the keys in order).
        n = sum(1 for t, _, _ in self.all() if t == base + "/reply")
        self.send(base + "/set/" + verb, payload)
        end = time.time() + timeout
        while time.time() < end:
            replies = [p for t, p, _ in self.all() if t == base + "/reply"]
            if len(replies) > n:
                return json.loads(replies[n], **load)
            time.sleep(0.01)
        raise AssertionError("no reply to %s %r" % (verb, payload))

    def close(self):
        if self.c is not None:
            self.c.loop_stop()
            self.c.disconnect()
            self.c = None


def retained(broker, topic_filter="#", wait=1.0, **kw):
    # Every retained message the broker holds under topic_filter: {topic: payload}.
    w = Watcher(broker, (topic_filter,), **kw)
    time.sleep(wait)
    out = {t: p for t, p, r in w.all() if r}
    w.close()
    return out
