// POSIX (unix port) back end: termios serial device or pty; motor PWM is a stand-in
// that only validates calls (the bindings keep the levels so tests can read them back).
#if !defined(ESP_PLATFORM) && (defined(__unix__) || defined(__APPLE__))

#ifndef _DEFAULT_SOURCE
#define _DEFAULT_SOURCE  // cfmakeraw, cfsetspeed with -std=c99
#endif
#ifndef _GNU_SOURCE
#define _GNU_SOURCE  // ppoll
#endif

#include "stbus_port.h"
#include "stbus_bridge.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

uint64_t stbus_ticks_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

static int set_baud(struct termios *t, uint32_t baud) {
    #if defined(__APPLE__)
    return cfsetspeed(t, (speed_t)baud) == 0 ? 0 : EINVAL;
    #else
    static const struct { uint32_t baud; speed_t code; } table[] = {
        {9600, B9600}, {19200, B19200}, {38400, B38400}, {57600, B57600},
        {115200, B115200}, {230400, B230400},
        #ifdef B500000
        {500000, B500000}, {1000000, B1000000},
        #endif
        #ifdef B2000000
        {2000000, B2000000},
        #endif
    };
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) {
        if (table[i].baud == baud) {
            return cfsetspeed(t, table[i].code) == 0 ? 0 : EINVAL;
        }
    }
    return EINVAL;  // 128000 and 250000 have no termios code
    #endif
}

int stbus_uart_open(stbus_uart_t *u, const char *path, int uart_num, uint32_t baud,
    int tx_pin, int rx_pin) {
    (void)uart_num;
    (void)tx_pin;
    (void)rx_pin;
    u->handle = -1;
    u->baud = baud;
    if (path == NULL) {
        return EINVAL;
    }
    int fd = open(path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        return errno;
    }
    struct termios t;
    int err = 0;
    if (tcgetattr(fd, &t) != 0) {
        err = errno;  // not a tty
    } else {
        cfmakeraw(&t);
        t.c_cflag |= CLOCAL | CREAD;
        t.c_cc[VMIN] = 0;  // read() returns what is there; poll() does the waiting
        t.c_cc[VTIME] = 0;
        err = set_baud(&t, baud);
        if (err == 0 && tcsetattr(fd, TCSANOW, &t) != 0) {
            err = errno;
        }
    }
    if (err != 0) {
        close(fd);
        return err;
    }
    tcflush(fd, TCIOFLUSH);
    u->handle = fd;
    return 0;
}

void stbus_uart_close(stbus_uart_t *u) {
    if (u->handle >= 0) {
        close(u->handle);
        u->handle = -1;
    }
}

int stbus_uart_flush_input(stbus_uart_t *u) {
    return tcflush(u->handle, TCIFLUSH) == 0 ? 0 : errno;
}

// Wait for `events` up to timeout_us. Returns 0 (ready or timed out), EINTR or an errno.
static int wait_fd(int fd, short events, uint32_t timeout_us, short *revents) {
    struct pollfd p = {.fd = fd, .events = events, .revents = 0};
    #if defined(__linux__)
    struct timespec ts = {.tv_sec = timeout_us / 1000000u, .tv_nsec = (long)(timeout_us % 1000000u) * 1000L};
    int r = ppoll(&p, 1, &ts, NULL);
    #else
    int r = poll(&p, 1, (int)((timeout_us + 999u) / 1000u));
    #endif
    *revents = r > 0 ? p.revents : 0;
    return r < 0 ? errno : 0;
}

// send() on a socket (MSG_NOSIGNAL: a closed peer is EPIPE, not SIGPIPE), else write().
static ssize_t send_or_write(int fd, const uint8_t *buf, size_t n) {
    ssize_t r = send(fd, buf, n, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (r < 0 && errno == ENOTSOCK) {
        r = write(fd, buf, n);
    }
    return r;
}

// Every byte into the descriptor within a second (nobody reading: ETIMEDOUT).
static int write_all(int fd, const uint8_t *buf, size_t n) {
    size_t off = 0;
    uint64_t t0 = stbus_ticks_us();
    while (off < n) {
        ssize_t r = send_or_write(fd, buf + off, n - off);
        if (r > 0) {
            off += (size_t)r;
            continue;
        }
        if (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
            return errno;
        }
        if (stbus_ticks_us() - t0 > 1000000u) {
            return ETIMEDOUT;  // nobody drains the line
        }
        short rev;
        int err = wait_fd(fd, POLLOUT, 10000u, &rev);
        if (err != 0 && err != EINTR) {
            return err;
        }
    }
    return 0;
}

int stbus_uart_write(stbus_uart_t *u, const uint8_t *buf, size_t n) {
    int err = write_all(u->handle, buf, n);
    if (err != 0) {
        return err;
    }
    while (tcdrain(u->handle) != 0) {
        if (errno != EINTR) {
            return errno;
        }
    }
    return 0;
}

int stbus_uart_read(stbus_uart_t *u, uint8_t *buf, size_t n, uint32_t timeout_us, size_t *got) {
    uint64_t t0 = stbus_ticks_us();
    *got = 0;
    while (*got < n) {
        // With VMIN = VTIME = 0 an empty tty reads 0 (not EAGAIN).
        ssize_t r = read(u->handle, buf + *got, n - *got);
        if (r > 0) {
            *got += (size_t)r;
            continue;
        }
        if (r < 0 && errno == EINTR) {
            return EINTR;
        }
        if (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
            return errno;
        }
        uint64_t el = stbus_ticks_us() - t0;
        if (el >= timeout_us) {
            break;
        }
        short rev;
        int err = wait_fd(u->handle, POLLIN, (uint32_t)(timeout_us - el), &rev);
        if (err != 0) {
            return err;
        }
        if ((rev & (POLLHUP | POLLERR | POLLNVAL)) && !(rev & POLLIN)) {
            return EIO;  // device gone or pty master closed
        }
    }
    return 0;
}

// ---- bridge endpoints and pumps (stbus_bridge.h) ----
// Any descriptor works as an endpoint: the bus's tty, the host's pty or socket.

static int fd_read_some(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_us, size_t *got) {
    int fd = ((stbus_uart_t *)ctx)->handle;
    *got = 0;
    short rev = 0;
    int err = wait_fd(fd, POLLIN, timeout_us, &rev);
    if (err != 0) {
        return err;
    }
    if (rev == 0) {
        return 0;  // nothing within timeout_us
    }
    ssize_t r = read(fd, buf, cap);
    if (r > 0) {
        *got = (size_t)r;
        return 0;
    }
    if (r == 0) {
        // A socket's orderly close; a tty in raw mode with VMIN 0 reads 0 only
        // when poll said readable because of a hang-up.
        return EPIPE;
    }
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
        return 0;
    }
    return errno;
}

static int fd_send(void *ctx, const uint8_t *buf, size_t n) {
    return write_all(((stbus_uart_t *)ctx)->handle, buf, n);
}

void stbus_end_uart(stbus_end_t *e, stbus_uart_t *u) {
    e->read_some = fd_read_some;
    e->send = fd_send;
    e->ctx = u;
}

void stbus_end_socket(stbus_end_t *e, stbus_uart_t *u) {
    stbus_end_uart(e, u);
}

// A host has no console UART to take: a pty or socket is the host side there.
int stbus_console_take(stbus_end_t *e, stbus_uart_t *u, int uart_num, uint32_t baud) {
    (void)e;
    (void)uart_num;
    (void)baud;
    u->handle = -1;
    return ENODEV;
}

void stbus_console_release(stbus_uart_t *u) {
    (void)u;
}

static void *pump_thread(void *arg, int to_bus) {
    stbus_bridge_t *b = arg;
    stbus_bridge_pump(b, to_bus);
    __atomic_sub_fetch(&b->running, 1, __ATOMIC_SEQ_CST);
    return NULL;
}

static void *pump_to_bus(void *arg) {
    return pump_thread(arg, 1);
}

static void *pump_to_host(void *arg) {
    return pump_thread(arg, 0);
}

int stbus_bridge_start(stbus_bridge_t *b) {
    // Detached threads; join waits for `running` to reach 0, on every back end alike.
    pthread_attr_t attr;
    pthread_t t;
    if (pthread_attr_init(&attr) != 0) {
        return ENOMEM;
    }
    pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
    __atomic_store_n(&b->running, 2, __ATOMIC_SEQ_CST);
    int err = pthread_create(&t, &attr, pump_to_bus, b);
    if (err == 0) {
        err = pthread_create(&t, &attr, pump_to_host, b);
        if (err != 0) {
            __atomic_sub_fetch(&b->running, 1, __ATOMIC_SEQ_CST);  // the second never ran
            stbus_bridge_stop(b);
        }
    } else {
        __atomic_store_n(&b->running, 0, __ATOMIC_SEQ_CST);
    }
    pthread_attr_destroy(&attr);
    if (err != 0) {
        stbus_bridge_join(b);
    }
    return err;
}

void stbus_bridge_join(stbus_bridge_t *b) {
    stbus_bridge_stop(b);
    struct timespec ms = {0, 1000000L};
    while (__atomic_load_n(&b->running, __ATOMIC_SEQ_CST) > 0) {
        nanosleep(&ms, NULL);
    }
}

// Motor PWM stand-in: no hardware on a host.
int stbus_pwm_init(stbus_pwm_t *m) {
    if (m->n == 0 || m->n > STBUS_PWM_MAX_CH || m->freq == 0) {
        return EINVAL;
    }
    for (int i = 0; i < STBUS_PWM_MAX_CH; i++) {
        m->ledc_ch[i] = -1;
    }
    m->duty_bits = 16;
    m->active = 1;
    return 0;
}

int stbus_pwm_apply(stbus_pwm_t *m, const stbus_motor_level_t *levels) {
    (void)levels;
    return m->active ? 0 : EBADF;
}

int stbus_pwm_standby(stbus_pwm_t *m, int on) {
    (void)on;
    return m->active ? 0 : EBADF;
}

void stbus_pwm_deinit(stbus_pwm_t *m) {
    m->active = 0;
}

#else
typedef int stbus_posix_unused_t;  // keep the translation unit non-empty
#endif
