# make firmware VARIANT=OTA: ESP32_GENERIC's OTA layout (two 1.5 MiB app
# partitions, partitions-4MiB-ota.csv) with the bootloader's rollback on,
# so firmware updates over WiFi can come back from a bad image.
set(SDKCONFIG_DEFAULTS
    ${SDKCONFIG_DEFAULTS}
    boards/ESP32_GENERIC/sdkconfig.ota
    ${MICROPY_BOARD_DIR}/../sdkconfig.rollback
)
