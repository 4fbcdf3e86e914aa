# The host tests' helpers (CPython only; the pure tests' own, which the
# MicroPython VM runs too, are tests/pure/helpers.py). This face imports
# nothing; its parts:
#   sim_proc.py       tools/sim.py as a process on either runtime: console, log, HTTP
#   http_sim.py       tools/sim.py serving HTTP, for the real-socket and browser tests
#   api_server.py     the app's REST server in-process on a free loopback port
#   ws_client.py      a raw WebSocket client (frames exactly as a test builds them)
#   half_sent.py      raw HTTP clients that stop half-way (the connection limits)
#   ble_rig.py        the app in BLE mode with a central on a virtual link
#   bridge_rig.py     the bridge tests' TCP client (the processes: tools/bridge_procs.py)
#   ota_sim.py        update tests on the simulator (a package copy, tools/ota.py)
#   mqtt_broker.py    mosquitto on a free loopback port and a recording paho client
#   fake_mpremote.py  mpremote's command line with a folder as the board
#   fakes/            aioble and bluetooth for CPython, written to their real APIs
