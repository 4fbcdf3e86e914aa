// ESP32 Motor & Servo Controller, four_motor build (ESP32_GENERIC module).
#define MICROPY_HW_BOARD_NAME "ESP32 Motor Controller (four_motor)"
#define MICROPY_HW_MCU_NAME "ESP32"
#define MICROPY_PY_NETWORK_HOSTNAME_DEFAULT "esp32-motor"
