# What a custom firmware image freezes: a MicroPython manifest, read by the
# esp32 port's build (see README "Getting firmware on a board"). Relative paths
# are from this file. `make firmware` fills build/deps/ (the pinned microdot
# release, `make frozen-deps`) and build/gen/ (`tools/frozen.py gen`) first.
# tools/deploy.py puts the same modules on stock MicroPython; tests/test_manifest.py
# keeps the two in step.

# The port's own modules: asyncio, network helpers, the esp32 drivers.
include("$(PORT_DIR)/boards/manifest.py")

# micropython-lib, only the parts in use: aioble's peripheral role (advertise)
# and GATT server, and the OLED driver.
require("aioble-peripheral")
require("aioble-server")
require("ssd1306")

# microdot from its pinned PyPI release (requirements.txt), only the modules the
# HTTP API uses.
package(
    "microdot",
    files=("__init__.py", "microdot.py", "helpers.py", "websocket.py"),
    base_path="build/deps/microdot",
)

# The firmware package, every module of it.
package("esp32motor", base_path="lib")

# The entry point. MicroPython runs a frozen main.py (before any on the
# filesystem), so a freshly flashed board starts the app with no file copied.
module("main.py")

# The controller page as bytes in flash, generated from lib/esp32motor/http/ui.html.
module("esp32motor_ui.py", base_path="build/gen")
