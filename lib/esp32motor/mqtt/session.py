# The MQTT session (README "MQTT and Home Assistant"): one task that keeps a
# broker connection while WiFi is up, publishes status/state (and Home
# Assistant discovery, ha.py), and turns messages on
# <base>/set/... into the same command calls as HTTP. Settings are read at
# each connect; a change to one of them reconnects, no reboot.
import asyncio
import json

from ..compat import const, in_order, obj, ticks_diff
from ..errors import CommandError
from .client import Client, MQTTError, parse_publish

_KEEPALIVE_S = const(30)
_TIMEOUT_MS = const(5000)    # connect + CONNACK, and any write
_BACKOFF_MS = const(1000)    # first retry; doubles up to _BACKOFF_MAX_MS
_BACKOFF_MAX_MS = const(60000)
_TICK_MS = const(50)         # the session loop's poll: state at most 20 a second
_KEYS = ("mqtt_host", "mqtt_port", "mqtt_user", "mqtt_password", "mqtt_client_id", "mqtt_base",
         "mqtt_discovery")
_QUIET = ("flash", "st_telemetry")  # topics that do not republish the state (the period does)
USAGE = "set/motors, set/motor/<id>, set/servo, set/stop, set/heartbeat"
WHO = "mqtt"  # who holds control: MQTT 3.1.1 does not say which client sent a message


def names(app):
    # (client id, base topic, chip id in hex) from the settings; the
    # defaults follow the board's hostname and its unique id.
    get = app.settings.get
    chip = "".join("%02x" % b for b in app.board.unique_id()[-3:])
    cid = get("mqtt_client_id") or "%s-%s" % (get("hostname"), chip)
    return cid, get("mqtt_base") or "esp32motor/" + cid, chip


class Mqtt:
    client = None      # the connected Client, else None
    lost = None        # why the reader stopped (the connection is gone)

    def __init__(self, app):
        self.app = app
        self.cmd = app.commands
        self.dirty = True
        self.reconf = False
        self._conf = self._config()
        app.state.subscribe(self._changed)

    def _config(self):
        get = self.app.settings.get
        return [get(k) for k in _KEYS]

    def _changed(self, topic):
        if topic == "settings":
            if self._config() != self._conf:
                self.reconf = True
        elif topic not in _QUIET:
            self.dirty = True

    # --- the connection, with backoff ------------------------------------
    async def run(self):
        app = self.app
        board, log = app.board, app.log
        backoff = _BACKOFF_MS
        failed = None  # the last failure logged, so a long outage logs once
        while True:
            self.reconf = False
            self._conf = self._config()
            host = self._conf[0]
            if not host or app.state.wifi_status != "connected":
                await board.sleep_ms(500)
                continue
            try:
                await self._session(host)
                backoff = _BACKOFF_MS  # a clean end: a settings change
                failed = None
                continue
            except asyncio.CancelledError:
                raise
            except Exception as e:
                why = str(e) or type(e).__name__
            finally:
                self._dropped()
            if why != failed:
                log("mqtt: %s:%d %s, retrying (every %d s at most)" % (host, self._conf[1], why, _BACKOFF_MAX_MS // 1000))
                failed = why
            t0 = board.ticks_ms()
            while ticks_diff(board.ticks_ms(), t0) < backoff and not self.reconf:
                await board.sleep_ms(100)
            backoff = min(backoff * 2, _BACKOFF_MAX_MS)

    def _dropped(self):
        # The broker is gone: if MQTT held control, its controller can no
        # longer send heartbeats or a stop, so the motors stop (as a closed
        # WebSocket's).
        c, self.client = self.client, None
        if c is not None:
            self.app.log("mqtt: disconnected")
        self.cmd.let_go(WHO, "mqtt disconnect")

    async def _session(self, host):
        app = self.app
        board = app.board
        _, port, user, password, _, _, discovery = self._conf
        cid, base, chip = names(app)
        self.base = base
        status = base + "/status"
        c = Client(_TIMEOUT_MS)
        try:
            await c.connect(host, port, cid, user, password, status, "offline", _KEEPALIVE_S)
        except Exception:
            await c.close()
            raise
        self.client = c
        self.lost = None
        app.log("mqtt: connected to %s:%d as %s, topics under %s/" % (host, port, cid, base))
        await c.subscribe(base + "/set/#")
        await c.publish(status, "online", True)
        if discovery:
            # loaded on first use: only with Home Assistant discovery on
            from .ha import configs

            for topic, payload in configs(app, cid, base, chip):
                await c.publish(topic, payload, True)
        reader = asyncio.create_task(self._reader(c))
        last = None
        sent = pinged = board.ticks_ms()
        self.dirty = True
        try:
            while True:
                if self.lost is not None:
                    raise self.lost
                if app.state.wifi_status != "connected":  # the socket goes with the station
                    raise MQTTError("lost with WiFi")
                if self.reconf:
                    if discovery and not app.settings.get("mqtt_discovery"):
                        # turned off: empty retained configs remove the device from Home Assistant
                        from .ha import configs

                        for topic, _ in configs(app, cid, base, chip):
                            await c.publish(topic, b"", True)
                    await c.publish(status, "offline", True)  # a clean DISCONNECT drops the will
                    await c.disconnect()
                    t0 = board.ticks_ms()
                    while self.lost is None and ticks_diff(board.ticks_ms(), t0) < _TIMEOUT_MS:
                        await board.sleep_ms(10)  # until the broker closes: it has read everything
                    return
                now = board.ticks_ms()
                period = app.settings.get("mqtt_telemetry_ms")
                due = period and ticks_diff(now, sent) >= period
                if self.dirty or due:
                    self.dirty = False
                    s = self.cmd.snapshot()
                    up, heap = s.pop("uptime_ms"), s.pop("free_heap")
                    key = json.dumps(s)
                    if key != last or due:
                        last = key
                        s["uptime_ms"], s["free_heap"] = up, heap
                        await c.publish(base + "/state", json.dumps(s), True)
                        sent = now
                if ticks_diff(now, pinged) >= _KEEPALIVE_S * 500:
                    await c.ping()
                    pinged = now
                s = key = None
                await board.sleep_ms(_TICK_MS)
        finally:
            reader.cancel()
            await c.close()

    async def _reader(self, c):
        # Incoming packets; a silent broker (no PINGRESP within the keep-alive)
        # counts as gone. Each command yields once, so a flood of them leaves
        # the loop to HTTP, the console and the safety check.
        try:
            while True:
                first, body = await asyncio.wait_for(c.read(), _KEEPALIVE_S * 1.5)
                if first & 0xF0 == 0x30 and body is not None:
                    topic, payload, retained = parse_publish(first, body)
                    await c.publish(self.base + "/reply", json.dumps(self.command(topic, payload, retained)))
                elif first == 0x90 and body and body[-1] & 0x80:
                    self.app.log("mqtt: the broker refused the subscription to %s/set/#" % self.base)
                await asyncio.sleep(0)
        except asyncio.CancelledError:
            raise
        except asyncio.TimeoutError:
            self.lost = MQTTError("went silent for %d s" % (_KEEPALIVE_S * 3 // 2))
        except Exception as e:
            self.lost = e

    # --- commands ----------------------------------------------------------
    def command(self, topic, payload, retained):
        # One message -> the reply object: the result HTTP would answer, or
        # {"error": ...} with HTTP's message (nothing changed). Keys in the
        # API reference's order, as HTTP writes them (compat.in_order).
        cmd = self.cmd
        ids = self.app.state.motor_ids
        verb = topic[len(self.base) + 5:]  # after "<base>/set/"
        try:
            if retained:  # a stored command would move a motor at every reconnect
                raise CommandError("Retained commands are ignored: publish %s without retain" % topic)
            try:
                text = bytes(payload).decode().strip()
            except UnicodeError:
                raise CommandError("Payload must be UTF-8")
            if verb == "motors":
                r = in_order(cmd.set_named_motors(_object(text, 'set/motors takes a JSON object of powers, e.g. {"a": 50}'),
                                                  WHO), ids)
            elif verb[:6] == "motor/":
                m = verb[6:]
                r = obj("motor", m, "power", cmd.set_motor(m, text, WHO))
            elif verb == "servo":
                r = {"angle": cmd.set_servo(text)}
            elif verb == "stop":
                cmd.set_all_motors(0, WHO)
                r = in_order(self.app.state.motor_dict(), ids)
            elif verb == "heartbeat":
                t = None
                if text:
                    t = _object(text, 'set/heartbeat takes nothing or {"timeout_ms": <ms>}').get("timeout_ms")
                r = in_order(cmd.heartbeat(t, WHO), ("ok", "timeout_ms"))  # as /heartbeat
            else:
                raise CommandError("Unknown command topic '%s' (%s)" % (verb, USAGE))
        except CommandError as e:
            return {"error": e.message}
        return r


def _object(text, usage):
    try:
        msg = json.loads(text)
    except ValueError:
        msg = None
    if not isinstance(msg, dict):
        raise CommandError(usage)
    return msg

