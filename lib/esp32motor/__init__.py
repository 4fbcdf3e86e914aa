# ESP32 Motor & Servo Controller firmware package.
VERSION = "0.1.0"
