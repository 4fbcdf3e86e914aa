# Console `get` and `set`: the command layer's validation and messages,
# secrets masked, nothing changed by a rejected line.
from esp32motor.console.session import secret_from
from test_console_cmds import Base


class SettingsConsoleTest(Base):
    async def test_get_lists_every_setting_masked(self):
        await self.say("wifi net pw-unique-1")
        out = await self.say("get")
        self.assertEqual(out[0], "settings:")
        for name in ("motor_timeout_ms", "ble_disconnect_stop", "low_battery_mv", "api_token", "hostname", "watchdog_s"):
            self.assertTrue(any(l.startswith("  %s = " % name) for l in out), name)
        self.assertTrue("  wifi_password = ********" in out)
        self.assertFalse(any("pw-unique-1" in l for l in out))
        self.assertEqual(await self.say("get ble_disconnect_stop"), ["ble_disconnect_stop = 1"])
        self.assertEqual(await self.say("get low_battery_mv"), ["low_battery_mv = 9600"])

    async def test_set_applies_and_persists(self):
        self.assertEqual(await self.say("set motor_timeout_ms 750"), ["settings: motor_timeout_ms = 750"])
        self.assertEqual(self.app.commands.motor_timeout_ms(), 750)
        self.assertEqual(await self.say("set ble_disconnect_stop off"), ["settings: ble_disconnect_stop = 0"])
        self.assertEqual(await self.say("set hostname robot-2"),
                         ["settings: hostname = robot-2 (takes effect after reboot)"])
        self.assertEqual(await self.say("set api_token tok-unique-2"), ["settings: api_token = ********"])
        self.assertEqual(self.app.settings.get("api_token"), "tok-unique-2")
        self.assertEqual(await self.say("set api_token"), ["settings: api_token = "])
        self.assertEqual(self.app.settings.get("api_token"), "")
        self.assertFalse(any("tok-unique-2" in l for l in self.app.logs))

    async def test_rejected(self):
        u = " (usage: set <name> [<value>])"
        await self.rejected("set", "error: missing argument" + u)
        await self.rejected("set a b c", "error: too many arguments" + u)
        await self.rejected("set nope 1", "error: Unknown setting 'nope'" + u)
        await self.rejected("set motor_timeout_ms -5", "error: motor_timeout_ms must be between 0 and 600000" + u)
        await self.rejected("set motor_timeout_ms 1.5", "error: motor_timeout_ms must be between 0 and 600000" + u)
        await self.rejected("set watchdog_s", "error: watchdog_s must be between 0 and 3600" + u)
        await self.rejected("set hostname Bad_Host", "error: hostname must be 1-32 characters of a-z, 0-9 and '-'" + u)
        await self.rejected("set board {}", "error: board is set by the build or deploy tool" + u)
        await self.rejected("get nope", "error: Unknown setting 'nope' (usage: get [<name>])")

    def test_set_values_are_typed_masked(self):
        self.assertEqual(secret_from(b"set api_token abc"), 14)
        self.assertEqual(secret_from(b"get api_token"), -1)
