// Transparent servo-bus bridge: bytes from the host side (USB serial, a TCP client, a
// pty) go to the bus as soon as they arrive and the bus's bytes go back, with no packet
// parsing, so any Feetech instruction passes. Portable C99, no MicroPython, no malloc.
// Each side is an endpoint of the port layer (stbus_port.h): the back end makes them
// (stbus_end_*) and runs one pump per direction in its own thread or task.
#ifndef STBUS_BRIDGE_H
#define STBUS_BRIDGE_H

#include <stddef.h>
#include <stdint.h>

#include "stbus_port.h"

// A read_some result beyond errno's range: a break condition was held on the line.
#define STBUS_ERR_BREAK (10000)

// Longest a pump waits for bytes before it checks whether the bridge was stopped.
#define STBUS_BRIDGE_SLICE_US (20000u)
#define STBUS_BRIDGE_CHUNK (256)

typedef struct {
    // Wait up to timeout_us for the first byte, then take what is already buffered, up
    // to cap; *got = bytes stored. Returns 0, or an errno (EPIPE: the peer closed) or
    // STBUS_ERR_BREAK.
    int (*read_some)(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_us, size_t *got);
    // Hand all n bytes to the transmitter (or socket); does not wait for the wire.
    int (*send)(void *ctx, const uint8_t *buf, size_t n);
    void *ctx;
} stbus_end_t;

// Why a bridge ended (end); RUNNING while it has not.
#define STBUS_BRIDGE_RUNNING (0)
#define STBUS_BRIDGE_STOPPED (1)      // stbus_bridge_stop()
#define STBUS_BRIDGE_HOST_CLOSED (2)  // the host side hung up (TCP client gone)
#define STBUS_BRIDGE_BREAK (3)        // a break held on the host line
#define STBUS_BRIDGE_HOST_ERROR (4)
#define STBUS_BRIDGE_BUS_ERROR (5)

typedef struct {
    stbus_end_t host, bus;
    // Shared by the two pumps and the owner: read and written with __atomic builtins.
    int stop;              // set to end both pumps within a slice
    int end;               // first reason to end, then fixed
    int running;           // pumps still running (the back end's threads)
    int err;               // the errno behind HOST_ERROR / BUS_ERROR
    uint8_t echo;          // one-wire bus: drop the echo of what went to it
    uint32_t echo_pending; // bytes sent to the bus whose echo has not come back yet
    uint32_t to_bus, to_host, echo_dropped;  // byte counts (wrap); each has one writer
} stbus_bridge_t;

void stbus_bridge_init(stbus_bridge_t *b, const stbus_end_t *host, const stbus_end_t *bus, int echo);

// One pass of one direction (to_bus: host to bus, else bus to host): wait up to
// timeout_us for bytes and forward them. Returns the end reason, RUNNING to go on.
int stbus_bridge_step(stbus_bridge_t *b, int to_bus, uint32_t timeout_us);

// Steps one direction until the bridge ends; returns the end reason.
int stbus_bridge_pump(stbus_bridge_t *b, int to_bus);

// Ask both pumps to end (thread-safe; the back end's join waits for them).
void stbus_bridge_stop(stbus_bridge_t *b);

// ---- provided by the back end (stbus_posix.c / stbus_esp32.c) ----

// An endpoint over an open stbus_uart_t: the servo bus, or (POSIX) any file descriptor
// in u->handle: a pty, a serial device, a connected socket.
void stbus_end_uart(stbus_end_t *e, stbus_uart_t *u);

// The host side on a connected socket (POSIX: any descriptor, as stbus_end_uart;
// ESP32: an lwIP socket). The caller keeps and closes it.
void stbus_end_socket(stbus_end_t *e, stbus_uart_t *u);

// The host side on the console UART (ESP32: uart_num 0, taken from the REPL at baud
// until stbus_console_release); ENODEV where there is none to take (POSIX).
int stbus_console_take(stbus_end_t *e, stbus_uart_t *u, int uart_num, uint32_t baud);
void stbus_console_release(stbus_uart_t *u);

// Start one pump per direction in its own thread/task; returns 0 or an errno.
int stbus_bridge_start(stbus_bridge_t *b);
// Stop the bridge and wait until both pumps returned.
void stbus_bridge_join(stbus_bridge_t *b);

#endif // STBUS_BRIDGE_H
