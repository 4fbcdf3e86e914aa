// Hardware layer for the stbus module: serial link and motor PWM. No MicroPython
// headers, so the POSIX build and the transaction logic can be tested with plain gcc.
// Implemented by stbus_esp32.c (ESP-IDF) or stbus_posix.c (termios); stbus_link.c
// holds the port-independent transaction. Errors are returned as positive errno values.
#ifndef STBUS_PORT_H
#define STBUS_PORT_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
    int handle;  // POSIX: file descriptor; ESP32: UART number; -1 when closed
    uint32_t baud;
} stbus_uart_t;

// path is used on POSIX, uart_num/tx_pin/rx_pin on ESP32.
int stbus_uart_open(stbus_uart_t *u, const char *path, int uart_num, uint32_t baud,
    int tx_pin, int rx_pin);
void stbus_uart_close(stbus_uart_t *u);
int stbus_uart_flush_input(stbus_uart_t *u);
// Returns once every byte has left the transmitter.
int stbus_uart_write(stbus_uart_t *u, const uint8_t *buf, size_t n);
// Reads until n bytes have arrived or timeout_us passed; *got = bytes stored.
// May return EINTR early (POSIX signal); *got is valid then too.
int stbus_uart_read(stbus_uart_t *u, uint8_t *buf, size_t n, uint32_t timeout_us, size_t *got);
uint64_t stbus_ticks_us(void);

// Called around every blocking step of a transaction: release / retake the GIL,
// and (in wait_end) run pending callbacks or raise KeyboardInterrupt.
typedef struct {
    void (*wait_begin)(void *ctx);
    void (*wait_end)(void *ctx);
    void *ctx;
} stbus_hooks_t;

// Longest a single blocking read lasts between hook calls, so Ctrl-C stays responsive.
#define STBUS_SLICE_US (20000u)

// Flush stale input, write tx, wait for TX done, drop tx_len echo bytes if echo, then
// read up to rx_max reply bytes until they arrived or timeout_us passed (counted from
// the end of TX, and again after the echo). Returns reply bytes stored, or -errno.
int stbus_transact(stbus_uart_t *u, const uint8_t *tx, size_t tx_len, uint8_t *rx,
    size_t rx_max, uint32_t timeout_us, int echo, const stbus_hooks_t *hooks);

// The same transaction in steps, for a caller that must not block (an event loop):
// stbus_begin flushes stale input and writes tx (returns once TX is done); each
// stbus_step then reads what arrived, waiting at most slice_us, and returns 0 while
// the reply is still due, 1 when the transaction is over (p->got reply bytes stored),
// or -errno. The state lives in *p; tx and rx must stay valid until the end. An echo
// that is not tx (a late one, a collision) ends the transaction with no reply.
typedef struct {
    uint8_t *rx;
    size_t rx_max;
    size_t got;       // reply bytes stored so far
    size_t skip;      // echo bytes still to drop
    uint64_t t0;      // the timeout counts from here (end of TX, end of the echo)
    uint32_t timeout_us;
    const uint8_t *tx; // what was sent: the echo must be these bytes
    size_t tx_len;
} stbus_pending_t;

int stbus_begin(stbus_uart_t *u, const uint8_t *tx, size_t tx_len, uint8_t *rx,
    size_t rx_max, uint32_t timeout_us, int echo, stbus_pending_t *p, const stbus_hooks_t *hooks);
int stbus_step(stbus_uart_t *u, stbus_pending_t *p, uint32_t slice_us, const stbus_hooks_t *hooks);

#define STBUS_PWM_MAX_CH (4)

typedef struct {
    int8_t pwm, in1, in2;  // GPIO numbers; in1/in2 may be -1 (unused)
} stbus_motor_pins_t;

typedef struct {
    uint16_t duty;  // 0..65535
    uint8_t in1, in2;
} stbus_motor_level_t;

typedef struct {
    stbus_motor_pins_t pins[STBUS_PWM_MAX_CH];
    int8_t ledc_ch[STBUS_PWM_MAX_CH];  // ESP32: LEDC channel per motor, -1 if none
    uint32_t freq;
    uint8_t n;
    int8_t stby;  // GPIO or -1
    uint8_t duty_bits;
    uint8_t active;
} stbus_pwm_t;

// Caller fills pins, n, freq, stby. Starts with duty 0, IN pins low, in standby.
int stbus_pwm_init(stbus_pwm_t *m);
int stbus_pwm_apply(stbus_pwm_t *m, const stbus_motor_level_t *levels);
// on != 0: STBY low (driver outputs off); on == 0: STBY high (driver enabled).
int stbus_pwm_standby(stbus_pwm_t *m, int on);
void stbus_pwm_deinit(stbus_pwm_t *m);

#endif // STBUS_PORT_H
