// The bridge core (stbus_bridge.c) with in-memory endpoints, one step at a time, then
// its POSIX pumps (two threads, stbus_posix.c) between socket pairs. Meant to run under
// ASan/UBSan or valgrind. Ends with the line "N passed, N failed".
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "stbus_bridge.h"

static int passed, failed;

#define CHECK(cond, ...) do { \
        if (cond) { passed++; } else { \
            failed++; printf("FAIL %s:%d: ", __FILE__, __LINE__); printf(__VA_ARGS__); printf("\n"); } \
} while (0)

// An endpoint whose reads hand out `in` in chunks of at most `chunk` bytes, then
// `err_at_end`; what is sent to it lands in `out`.
typedef struct {
    uint8_t in[2048];
    size_t in_len, in_pos, chunk;
    int err_at_end;
    int err_with_data;  // returned with the last chunk (a hang-up right after bytes)
    uint8_t out[4096];
    size_t out_len;
    int send_err;
    int reads;
} mem_t;

static int mem_read(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_us, size_t *got) {
    (void)timeout_us;
    mem_t *m = ctx;
    m->reads++;
    size_t left = m->in_len - m->in_pos;
    size_t n = left < cap ? left : cap;
    if (m->chunk && n > m->chunk) {
        n = m->chunk;
    }
    memcpy(buf, m->in + m->in_pos, n);
    m->in_pos += n;
    *got = n;
    if (m->in_pos == m->in_len) {
        return n > 0 ? m->err_with_data : m->err_at_end;
    }
    return 0;
}

static int mem_send(void *ctx, const uint8_t *buf, size_t n) {
    mem_t *m = ctx;
    if (m->send_err) {
        return m->send_err;
    }
    if (m->out_len + n > sizeof m->out) {
        abort();
    }
    memcpy(m->out + m->out_len, buf, n);
    m->out_len += n;
    return 0;
}

static void mem_feed(mem_t *m, const uint8_t *p, size_t n) {
    memcpy(m->in + m->in_len, p, n);
    m->in_len += n;
}

static stbus_end_t mem_end(mem_t *m) {
    stbus_end_t e = {mem_read, mem_send, m};
    return e;
}

static mem_t *mem_new(void) {
    mem_t *m = calloc(1, sizeof *m);
    if (m == NULL) {
        abort();
    }
    return m;
}

static const uint8_t PING1[] = {0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB};
static const uint8_t ACK1[] = {0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC};

static void test_transparent_both_ways(void) {
    mem_t *h = mem_new(), *bus = mem_new();
    stbus_end_t he = mem_end(h), be = mem_end(bus);
    stbus_bridge_t b;
    stbus_bridge_init(&b, &he, &be, 0);
    uint8_t all[1024];
    for (size_t i = 0; i < sizeof all; i++) {
        all[i] = (uint8_t)(i * 7 + (i >> 8));  // every byte value, no packet structure
    }
    mem_feed(h, all, sizeof all);
    h->chunk = 37;
    mem_feed(bus, ACK1, sizeof ACK1);
    mem_feed(bus, all, 300);
    int r = STBUS_BRIDGE_RUNNING;
    for (int i = 0; i < 100 && r == STBUS_BRIDGE_RUNNING; i++) {
        r = stbus_bridge_step(&b, 1, 0);
        if (r == STBUS_BRIDGE_RUNNING) {
            r = stbus_bridge_step(&b, 0, 0);
        }
    }
    CHECK(r == STBUS_BRIDGE_RUNNING, "no end reason while both sides are open (%d)", r);
    CHECK(bus->out_len == sizeof all && memcmp(bus->out, all, sizeof all) == 0, "host bytes reach the bus unchanged");
    CHECK(h->out_len == 306 && memcmp(h->out, ACK1, 6) == 0 && memcmp(h->out + 6, all, 300) == 0,
        "bus bytes reach the host unchanged");
    CHECK(b.to_bus == sizeof all && b.to_host == 306, "counts %u %u", (unsigned)b.to_bus, (unsigned)b.to_host);
    free(h);
    free(bus);
}

static void test_echo_dropped(void) {
    mem_t *h = mem_new(), *bus = mem_new();
    stbus_end_t he = mem_end(h), be = mem_end(bus);
    stbus_bridge_t b;
    stbus_bridge_init(&b, &he, &be, 1);
    mem_feed(h, PING1, sizeof PING1);
    CHECK(stbus_bridge_step(&b, 1, 0) == STBUS_BRIDGE_RUNNING, "host step");
    CHECK(b.echo_pending == 6, "echo pending %u", (unsigned)b.echo_pending);
    // the wire hears the request, then the reply, in reads that split both
    mem_feed(bus, PING1, sizeof PING1);
    mem_feed(bus, ACK1, sizeof ACK1);
    bus->chunk = 4;
    for (int i = 0; i < 5; i++) {
        stbus_bridge_step(&b, 0, 0);
    }
    CHECK(h->out_len == 6 && memcmp(h->out, ACK1, 6) == 0, "only the reply reaches the host (%zu bytes)", h->out_len);
    CHECK(b.echo_dropped == 6 && b.echo_pending == 0, "dropped %u", (unsigned)b.echo_dropped);
    free(h);
    free(bus);
}

static void test_host_closes_mid_packet(void) {
    mem_t *h = mem_new(), *bus = mem_new();
    stbus_end_t he = mem_end(h), be = mem_end(bus);
    stbus_bridge_t b;
    stbus_bridge_init(&b, &he, &be, 0);
    mem_feed(h, PING1, 3);
    h->err_with_data = EPIPE;
    CHECK(stbus_bridge_step(&b, 1, 0) == STBUS_BRIDGE_HOST_CLOSED, "a hang-up ends the bridge");
    CHECK(bus->out_len == 3 && memcmp(bus->out, PING1, 3) == 0, "the bytes before it still went to the bus");
    CHECK(stbus_bridge_step(&b, 0, 0) == STBUS_BRIDGE_HOST_CLOSED, "the other pump ends with the same reason");
    stbus_bridge_stop(&b);
    CHECK(b.end == STBUS_BRIDGE_HOST_CLOSED, "the first reason stays");
    free(h);
    free(bus);
}

static void test_end_reasons(void) {
    struct {
        int read_err, send_err, to_bus, want;
    } cases[] = {
        {STBUS_ERR_BREAK, 0, 1, STBUS_BRIDGE_BREAK},
        {ECONNRESET, 0, 1, STBUS_BRIDGE_HOST_CLOSED},
        {EBADF, 0, 1, STBUS_BRIDGE_HOST_ERROR},
        {EIO, 0, 0, STBUS_BRIDGE_BUS_ERROR},
        {0, EIO, 1, STBUS_BRIDGE_BUS_ERROR},      // sending to the bus failed
        {0, EPIPE, 0, STBUS_BRIDGE_HOST_CLOSED},  // sending to the host: it is gone
        {EINTR, 0, 1, STBUS_BRIDGE_RUNNING},
        {EAGAIN, 0, 0, STBUS_BRIDGE_RUNNING},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        mem_t *h = mem_new(), *bus = mem_new();
        stbus_end_t he = mem_end(h), be = mem_end(bus);
        stbus_bridge_t b;
        stbus_bridge_init(&b, &he, &be, 0);
        mem_t *src = cases[i].to_bus ? h : bus, *dst = cases[i].to_bus ? bus : h;
        mem_feed(src, ACK1, sizeof ACK1);
        src->err_with_data = cases[i].read_err;
        dst->send_err = cases[i].send_err;
        int r = stbus_bridge_step(&b, cases[i].to_bus, 0);
        CHECK(r == cases[i].want, "case %zu: end %d, want %d", i, r, cases[i].want);
        int e = cases[i].read_err ? cases[i].read_err : cases[i].send_err;
        CHECK(r == STBUS_BRIDGE_RUNNING || b.err == e, "case %zu: err %d", i, b.err);
        free(h);
        free(bus);
    }
}

static void test_stop(void) {
    mem_t *h = mem_new(), *bus = mem_new();
    stbus_end_t he = mem_end(h), be = mem_end(bus);
    stbus_bridge_t b;
    stbus_bridge_init(&b, &he, &be, 0);
    stbus_bridge_stop(&b);
    mem_feed(h, PING1, sizeof PING1);
    CHECK(stbus_bridge_pump(&b, 1) == STBUS_BRIDGE_STOPPED, "a stopped bridge pumps nothing");
    CHECK(bus->out_len == 0 && h->reads == 0, "no read after the stop");
    free(h);
    free(bus);
}

// ---- the POSIX pumps, two threads, between socket pairs ----

static void sleep_ms(long ms) {
    struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

static int wait_read(int fd, uint8_t *buf, size_t n, int ms) {
    size_t got = 0;
    while (got < n) {
        struct pollfd p = {fd, POLLIN, 0};
        if (poll(&p, 1, ms) <= 0) {
            break;
        }
        ssize_t r = read(fd, buf + got, n - got);
        if (r <= 0) {
            break;
        }
        got += (size_t)r;
    }
    return (int)got;
}

// A bridge in its threads between two socket pairs: the test holds host[0] and bus[0].
static void start_pair(int host[2], int bus[2], stbus_uart_t *hu, stbus_uart_t *bu, stbus_bridge_t *b) {
    if (socketpair(AF_UNIX, SOCK_STREAM, 0, host) != 0 || socketpair(AF_UNIX, SOCK_STREAM, 0, bus) != 0) {
        abort();
    }
    hu->handle = host[1];
    bu->handle = bus[1];
    stbus_end_t he, be;
    stbus_end_uart(&he, hu);
    stbus_end_uart(&be, bu);
    stbus_bridge_init(b, &he, &be, 0);
    CHECK(stbus_bridge_start(b) == 0, "start");
}

static void test_threads_over_sockets(void) {
    int host[2], bus[2];
    stbus_uart_t hu, bu;
    stbus_bridge_t b;
    start_pair(host, bus, &hu, &bu, &b);
    uint8_t buf[600], pkt[600];
    unsigned x = 99;
    int ok = 1;
    for (int round = 0; round < 200 && ok; round++) {
        size_t n = 1 + (size_t)(round * 37 % 599);
        for (size_t i = 0; i < n; i++) {
            x = x * 1103515245u + 12345u;
            pkt[i] = (uint8_t)(x >> 16);
        }
        ok = write(host[0], pkt, n) == (ssize_t)n && wait_read(bus[0], buf, n, 2000) == (int)n
            && memcmp(buf, pkt, n) == 0
            && write(bus[0], pkt, n) == (ssize_t)n && wait_read(host[0], buf, n, 2000) == (int)n
            && memcmp(buf, pkt, n) == 0;
    }
    CHECK(ok, "200 rounds of random chunks pass both ways byte for byte");
    // the client hangs up in the middle of a packet
    CHECK(write(host[0], PING1, 3) == 3, "write");
    close(host[0]);
    CHECK(wait_read(bus[0], buf, 3, 2000) == 3 && memcmp(buf, PING1, 3) == 0, "the partial packet reached the bus");
    // up to 10 s: the pump threads may be slow to run under valgrind on a loaded host
    for (int i = 0; i < 2000 && __atomic_load_n(&b.end, __ATOMIC_SEQ_CST) == STBUS_BRIDGE_RUNNING; i++) {
        sleep_ms(5);
    }
    CHECK(b.end == STBUS_BRIDGE_HOST_CLOSED, "end %d after the hang-up", b.end);
    stbus_bridge_join(&b);
    CHECK(b.running == 0, "both pumps returned");
    close(host[1]);
    close(bus[0]);
    close(bus[1]);
}

static void test_join_stops_an_idle_bridge(void) {
    int host[2], bus[2];
    stbus_uart_t hu, bu;
    stbus_bridge_t b;
    start_pair(host, bus, &hu, &bu, &b);
    sleep_ms(30);
    stbus_bridge_join(&b);
    CHECK(b.end == STBUS_BRIDGE_STOPPED && b.running == 0, "joined: end %d", b.end);
    for (int i = 0; i < 2; i++) {
        close(host[i]);
        close(bus[i]);
    }
}

int main(void) {
    test_transparent_both_ways();
    test_echo_dropped();
    test_host_closes_mid_packet();
    test_end_reasons();
    test_stop();
    test_threads_over_sockets();
    test_join_stops_an_idle_bridge();
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
