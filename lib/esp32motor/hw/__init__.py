# Hardware layer: the only code that touches machine, network, bluetooth,
# esp32 or the C module. Two peers implement the same Board interface:
#   hw.device.Board         the ESP32 (this package)
#   simulator.board.SimBoard  a simulated board (tools/simulator/, host and VM only)
#
# Board(storage_dir)
#   .name                    "device" or "sim"
#   .storage                 folder of the settings store
#   .motor_bank(cfg)         -> .count, .apply([(duty_u16, in1, in2), ...]), .enable(on) (TB6612 STBY high = driver on), .deinit()
#   .servo_output(cfg)       -> .pulse_us(us) (0 releases the output), .deinit()
#   .i2c(cfg)                -> machine.I2C-like: readfrom_mem, writeto_mem, scan
#   .display(cfg, i2c)       -> framebuf-like: fill, text, show, poweroff; None if absent
#   .st_bus(cfg)             -> (bus, "c" | "python"): the ST3215 transport
#   .c_bridge(bus, kind, host, baud, echo) -> the C servo-bus bridge (.end(), .stop(), .counts())
#                            or None: the Python twin runs (st3215/bridge.py)
#   .console_baud(baud)      optional: the console UART at the bridge's rate (0: back)
#   .wlan()                  -> network.WLAN(STA_IF)-like
#   .set_hostname(name)
#   .unique_id()             -> bytes that no other board has, the same every boot (MQTT client id)
#   .ble(binding)            -> the BLE binding: binding(bluetooth.UUID) (see ble/)
#   .boot_button()           -> True while the BOOT button is held
#   .watchdog(seconds)       -> .feed()
#   .console()               -> the serial console: .interactive, .getc(), .write(b); None if none
#   .reset()                 reboot (the simulator restarts the app in-process,
#                            or its process when an update changed the code)
#   .app_partitions()        -> (running, boot, next update) partition labels, next None
#                            with one app partition; None without partitions (ota_*.py)
#   .partition_size(label)   -> bytes
#   .write_block(label, n, buf) / .read_block(label, n, buf)   4 KiB block n (a write erases first)
#   .set_boot(label)         the partition the next reset boots (OSError: not a valid image)
#   .confirm_firmware()      the running firmware is kept (cancels the bootloader's rollback)
#   .reset_cause()           "power", "hard", "watchdog", "soft", "deepsleep" or "other"
#   .ticks_ms()              the clock every timeout uses
