# Home Assistant MQTT discovery (README "Home Assistant"): the retained
# homeassistant/<component>/<node>/<object>/config messages that make the
# board one device. Loaded on first use, only with mqtt_discovery on. Ids
# come from the chip id, so they stay the same across reboots and renames.
import json

from .. import VERSION

PREFIX = "homeassistant"


def configs(app, cid, base, chip):
    # Yields (topic, payload) for every entity of this build.
    node = "esp32motor_" + chip
    cfg = app.cfg
    device = {"identifiers": [node], "name": cid, "manufacturer": "esp32motor",
              "model": "ESP32 motor & servo controller (%s)" % cfg.motor_mode, "sw_version": VERSION}
    state = base + "/state"

    def entity(component, obj, name, extra):
        d = {"name": name, "unique_id": node + "_" + obj, "availability_topic": base + "/status",
             "device": device}
        d.update(extra)
        return "%s/%s/%s/%s/config" % (PREFIX, component, node, obj), json.dumps(d)

    for m in app.state.motor_ids:
        yield entity("number", "motor_" + m, "Motor " + m.upper(), {
            "command_topic": base + "/set/motor/" + m, "command_template": "{{ value | int }}",
            "state_topic": state, "value_template": "{{ value_json.motors.%s }}" % m,
            "min": -100, "max": 100, "step": 1, "mode": "slider", "unit_of_measurement": "%"})
    # a released servo's angle is null: "None", HA's payload_reset (unknown)
    yield entity("number", "servo", "Servo angle", {
        "command_topic": base + "/set/servo", "command_template": "{{ value | int }}",
        "state_topic": state, "value_template": "{{ value_json.servo.angle }}",
        "min": 0, "max": 180, "step": 1, "mode": "slider", "unit_of_measurement": "°"})
    yield entity("button", "stop", "Stop motors", {"command_topic": base + "/set/stop", "icon": "mdi:stop"})
    if cfg.has_battery:
        yield entity("sensor", "battery_voltage", "Battery voltage", {
            "state_topic": state, "value_template": "{{ value_json.battery.voltage_mv / 1000 }}",
            "device_class": "voltage", "state_class": "measurement", "unit_of_measurement": "V",
            "suggested_display_precision": 2})
        yield entity("sensor", "battery_percentage", "Battery", {
            "state_topic": state, "value_template": "{{ value_json.battery.percentage }}",
            "device_class": "battery", "state_class": "measurement", "unit_of_measurement": "%"})
    for obj, name, template in (("radio_mode", "Radio mode", "{{ value_json.radio.active }}"),
                                ("ip", "IP address", "{{ value_json.radio.ip }}"),
                                ("servo_count", "Bus servos", "{{ value_json.st.ids | count }}"),
                                ("last_stop", "Last stop", "{{ value_json.last_stop or 'none' }}")):
        yield entity("sensor", obj, name, {"state_topic": state, "value_template": template,
                                           "entity_category": "diagnostic"})
