# Updates over WiFi (README "Updates over WiFi"). This face imports nothing:
# main.py imports appslot through it before the app's package is chosen.
# Its parts:
#   appslot.py   which app boots and the boot record, at every boot (main.py,
#                safe mode)
#   status.py    status, probation, confirm and rollback: GET /ota, the console's
#                `ota`, the first boot after an update
#   receive.py   the upload: manifest, checks, bundles (an upload loads it)
#   format.py    the signed container format (with receive; the host's
#                tools/ota.py builds bundles with it)
#   firmware.py  firmware images into the next OTA partition (a firmware upload)
