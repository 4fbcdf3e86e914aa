# four_motor image on ESP32_GENERIC (4 MiB flash, no PSRAM). The port's
# base and BLE fragments are all the sdkconfig it needs.
set(SDKCONFIG_DEFAULTS
    boards/sdkconfig.base
    boards/sdkconfig.ble
)

# make firmware passes both on the command line too; with these a plain
# `make BOARD_DIR=...` in the esp32 port builds the same image.
set(MICROPY_FROZEN_MANIFEST ${MICROPY_BOARD_DIR}/manifest.py)
if(NOT USER_C_MODULES)
    set(USER_C_MODULES ${MICROPY_BOARD_DIR}/../../cmodules/micropython.cmake)
endif()
