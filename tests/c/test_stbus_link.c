// The stepped transaction (stbus_begin / stbus_step in stbus_link.c) over the POSIX
// back end on a pty: this test plays the servo on the master side. Meant to run under
// ASan/UBSan or valgrind. Ends with the line "N passed, N failed".
#define _XOPEN_SOURCE 600

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include "stbus_port.h"

static int passed, failed;

#define CHECK(cond, ...) do { \
        if (cond) { passed++; } else { \
            failed++; printf("FAIL %s:%d: ", __FILE__, __LINE__); printf(__VA_ARGS__); printf("\n"); } \
} while (0)

static const uint8_t PING1[6] = {0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB};
static const uint8_t ACK1[6] = {0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC};

// A pty whose slave the link opens; the master is the servo's side, raw.
static int open_master(char *name, size_t cap) {
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) != 0 || unlockpt(m) != 0) {
        return -1;
    }
    struct termios t;
    tcgetattr(m, &t);
    t.c_iflag = 0;
    t.c_oflag = 0;
    t.c_lflag = 0;
    t.c_cc[VMIN] = 0;
    t.c_cc[VTIME] = 0;
    tcsetattr(m, TCSANOW, &t);
    snprintf(name, cap, "%s", ptsname(m));
    return m;
}

// The request the link wrote, as the servo reads it.
static size_t take_request(int m, uint8_t *buf, size_t cap) {
    size_t got = 0;
    for (int i = 0; i < 200 && got < cap; i++) {
        ssize_t r = read(m, buf + got, cap - got);
        if (r > 0) {
            got += (size_t)r;
        } else {
            usleep(1000);
        }
        if (got >= 6) {
            break;
        }
    }
    return got;
}

static int steps_until_done(stbus_uart_t *u, stbus_pending_t *p, uint32_t slice, int *waits) {
    int r;
    *waits = 0;
    while ((r = stbus_step(u, p, slice, NULL)) == 0) {
        (*waits)++;
    }
    return r;
}

int main(void) {
    char name[128];
    int m = open_master(name, sizeof name);
    CHECK(m >= 0, "no pty");
    if (m < 0) {
        printf("%d passed, %d failed\n", passed, failed);
        return 1;
    }
    stbus_uart_t u;
    CHECK(stbus_uart_open(&u, name, -1, 1000000, -1, -1) == 0, "open %s", name);
    uint8_t rx[64], req[16];
    stbus_pending_t p;
    int waits = 0;

    // Timeouts: a reply the test writes after begin gets 2 s (a step returns as
    // soon as it is whole, so only a failure waits them out): under valgrind on
    // a loaded host the test's own read and write can take longer than 200 ms.

    // a silent servo: the 250 ms timeout is spent in 2 ms steps, then no reply
    // (at least 5 of them even when a loaded host stretches each step to 50 ms)
    CHECK(stbus_begin(&u, PING1, 6, rx, 6, 250000, 0, &p, NULL) == 0, "begin");
    CHECK(steps_until_done(&u, &p, 2000, &waits) == 1 && p.got == 0, "silent: got %u", (unsigned)p.got);
    CHECK(waits >= 5, "silent: only %d steps said still due", waits);
    CHECK(take_request(m, req, sizeof req) == 6 && memcmp(req, PING1, 6) == 0, "request on the wire");

    // a reply waiting before the first step; a zero slice is a pure poll
    CHECK(stbus_begin(&u, PING1, 6, rx, 6, 2000000, 0, &p, NULL) == 0, "begin 2");
    CHECK(stbus_step(&u, &p, 0, NULL) == 0, "nothing yet: still due");
    take_request(m, req, sizeof req);
    CHECK(write(m, ACK1, 6) == 6, "servo write");
    CHECK(steps_until_done(&u, &p, 2000, &waits) == 1 && p.got == 6 && memcmp(rx, ACK1, 6) == 0,
        "reply: got %u", (unsigned)p.got);

    // a one-wire line hears the request before the reply: the echo is dropped
    CHECK(stbus_begin(&u, PING1, 6, rx, 6, 2000000, 1, &p, NULL) == 0, "begin echo");
    take_request(m, req, sizeof req);
    CHECK(write(m, PING1, 6) == 6 && write(m, ACK1, 6) == 6, "echo + reply");
    CHECK(steps_until_done(&u, &p, 2000, &waits) == 1 && p.got == 6 && memcmp(rx, ACK1, 6) == 0,
        "echo: got %u", (unsigned)p.got);

    // half an echo: no reply can follow it
    CHECK(stbus_begin(&u, PING1, 6, rx, 6, 10000, 1, &p, NULL) == 0, "begin half echo");
    take_request(m, req, sizeof req);
    CHECK(write(m, PING1, 3) == 3, "half echo");
    CHECK(steps_until_done(&u, &p, 2000, &waits) == 1 && p.got == 0, "half echo: got %u", (unsigned)p.got);

    // stale bytes are flushed by the next begin; transact runs on begin/step
    CHECK(write(m, ACK1, 6) == 6, "stale");
    struct pollfd in = {u.handle, POLLIN, 0};  // arrived: the pty hands bytes over later on a loaded host
    CHECK(poll(&in, 1, 2000) == 1, "stale bytes never arrived");
    int r = stbus_transact(&u, PING1, 6, rx, 6, 20000, 0, NULL);
    CHECK(r == 0, "stale bytes taken for a reply: %d", r);
    take_request(m, req, sizeof req);

    // a partial reply ends at the timeout with what came (the timeout is
    // waited out: 500 ms, time enough for the test to write the part)
    CHECK(stbus_begin(&u, PING1, 6, rx, 16, 500000, 0, &p, NULL) == 0, "begin partial");
    take_request(m, req, sizeof req);
    CHECK(write(m, ACK1, 6) == 6, "servo write");
    CHECK(steps_until_done(&u, &p, 2000, &waits) == 1 && p.got == 6, "partial: got %u", (unsigned)p.got);

    // arguments and a closed link
    CHECK(stbus_begin(&u, NULL, 6, rx, 6, 1000, 0, &p, NULL) == -EINVAL, "tx NULL");
    CHECK(stbus_begin(&u, PING1, 6, rx, 6, 1000, 0, NULL, NULL) == -EINVAL, "p NULL");
    stbus_uart_close(&u);
    CHECK(stbus_step(&u, &p, 0, NULL) == -EBADF, "closed: step");
    CHECK(stbus_begin(&u, PING1, 6, rx, 6, 1000, 0, &p, NULL) == -EBADF, "closed: begin");
    close(m);
    printf("%d passed, %d failed\n", passed, failed);
    return failed != 0;
}
