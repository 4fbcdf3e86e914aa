# The WebSocket's logic on the real application: commands take the same
# path as HTTP, invalid ones change nothing, pushes are rate-limited.
import asyncio
import json

from esp32motor import http
from esp32motor.http import ws
from helpers import AsyncTestCase, make_app

# The command layer's texts, as the API reference gives them.
ANGLE_ERROR = "Angle must be between 0 and 180"
POWER_ERROR = "Power must be between -100 and 100"


def wire(obj):
    return json.loads(json.dumps(obj))


async def spin(n=20):
    for _ in range(n):
        await asyncio.sleep(0)


class WsTest(AsyncTestCase):
    def setUp(self):
        self.app = make_app("two_motor")
        http.create_app(self.app)
        self.hub = ws.Hub(self.app)
        self.sent = []
        self.client = self.new_client()
        self.st = self.app.state

    def new_client(self):
        sent = self.sent

        async def send(obj):
            sent.append((self.app.board.ticks_ms(), json.loads(json.dumps(obj))))

        c = ws.Client(self.hub, send)
        return c

    async def test_motors_servo_state(self):
        r = await self.client.handle('{"cmd": "motors", "b": "-40", "a": 40, "id": 7}')
        # as it goes out (json.loads: plain dicts, an OrderedDict equals none
        # on MicroPython), its motors in the order of /motors
        self.assertEqual(wire(r), {"type": "reply", "cmd": "motors", "id": 7, "result": {"a": 40, "b": -40}})
        self.assertEqual(list(r["result"]), ["a", "b"])
        r = await self.client.handle('{"cmd": "motors", "b": 5, "c": 9}')  # c unknown here, ignored
        self.assertEqual(wire(r["result"]), {"a": None, "b": 5})
        self.assertEqual(self.st.motors, [40, 5])
        self.assertEqual(self.app.board.bank.reading(0), (26214, 1, 0))
        r = await self.client.handle('{"cmd": "servo", "angle": 120}')
        self.assertEqual(r["result"], {"angle": 120})
        r = await self.client.handle('{"cmd": "state"}')
        self.assertEqual(r["result"]["motors"], {"a": 40, "b": 5})
        self.assertEqual(r["result"]["servo"], {"angle": 120})

    async def test_heartbeat(self):
        r = await self.client.handle('{"cmd": "heartbeat"}')
        self.assertEqual(r["type"], "reply")
        self.assertEqual(self.client.last_heartbeat_ms, self.app.board.ticks_ms())

    async def test_invalid_changes_nothing(self):
        await self.client.handle('{"cmd": "motors", "a": 10, "b": 20}')
        await self.client.handle('{"cmd": "servo", "angle": 30}')
        applied = self.app.board.bank.applied
        for text, error in (
            ('{"cmd": "motors", "a": 50, "b": 101}', POWER_ERROR),
            ('{"cmd": "motors", "a": 1.5}', POWER_ERROR),
            ('{"cmd": "motors", "a": true}', POWER_ERROR),
            ('{"cmd": "motors", "a": null}', POWER_ERROR),
            ('{"cmd": "motors", "a": "1.5"}', POWER_ERROR),
            ('{"cmd": "motors", "a": 99999999999999999999999999}', POWER_ERROR),
            ('{"cmd": "servo", "angle": 181}', ANGLE_ERROR),
            ('{"cmd": "servo"}', ANGLE_ERROR),
            ('{"cmd": "servo", "angle": "-0"}', ANGLE_ERROR),
            ('{"cmd": "fly"}', "Unknown cmd (motors, servo, heartbeat, state, st_telemetry)"),
            ('{"a": 5}', "Unknown cmd (motors, servo, heartbeat, state, st_telemetry)"),
            ("[1, 2]", "Message must be a JSON object"),
            ("not json", "Message must be a JSON object"),
            ("", "Message must be a JSON object"),
            ('{"cmd": "motors", "a": 5', "Message must be a JSON object"),
        ):
            r = await self.client.handle(text)
            self.assertEqual(r["type"], "error", text)
            self.assertEqual(r["status"], 400, text)
            self.assertEqual(r["error"], error, text)
            self.assertEqual(self.st.motors, [10, 20], text)
            self.assertEqual(self.st.servo_angle, 30, text)
        self.assertEqual(self.app.board.bank.applied, applied)

    async def test_only_the_holder_leaving_stops(self):
        watcher = self.new_client()
        await self.client.handle('{"cmd": "motors", "a": 10}')
        other = self.new_client()
        await other.handle('{"cmd": "motors", "b": 10}')  # takes control
        self.assertIs(self.app.commands.holder, other)
        self.hub.leave(watcher)   # never drove: nothing
        self.hub.leave(self.client)  # drove, but no longer holds control
        self.assertEqual(self.st.motors, [10, 10])
        self.hub.leave(other)     # the holder
        self.assertEqual(self.st.motors, [0, 0])
        self.assertEqual(self.st.last_stop, "websocket disconnect")
        self.assertEqual(self.hub.clients, [])

    async def test_pushes_at_most_20_per_second(self):
        c = self.client
        self.st.subscribe(c.changed)
        c.dirty.set()
        task = asyncio.create_task(c.pusher())
        await spin(3)
        for burst in range(3):  # bursts of changes faster than the push rate
            for p in range(1, 14):
                self.app.commands.set_motor("a", burst * 13 + p)
            await spin(50)
        c.close()
        await spin(5)
        task.cancel()
        self.st.unsubscribe(c.changed)
        times = [t for t, m in self.sent]
        self.assertTrue(len(self.sent) >= 2, len(self.sent))
        self.assertTrue(len(self.sent) <= 4, len(self.sent))  # first state + one per burst
        for a, b in zip(times, times[1:]):
            self.assertTrue(b - a >= ws.PUSH_MS, times)
        last = self.sent[-1][1]
        self.assertEqual(last["type"], "state")
        self.assertEqual(last["state"]["motors"], {"a": 39, "b": 0})  # the latest state goes out
