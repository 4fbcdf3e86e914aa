# MQTT front end (README "MQTT and Home Assistant"). The app imports this face
# only once a broker is set (a board without one pays nothing); its parts:
#   session.py  the broker connection and the commands on <base>/set/...,
#               loaded when the task starts
#   client.py   the MQTT 3.1.1 client, loaded with the session
#   ha.py       Home Assistant discovery, loaded only with mqtt_discovery on


async def run(app):
    # The app's MQTT task (app.start_mqtt).
    from .session import Mqtt

    await Mqtt(app).run()
