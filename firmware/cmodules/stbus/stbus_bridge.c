// Transparent bridge between a host endpoint and the servo bus (see stbus_bridge.h).
#include "stbus_bridge.h"

#include <errno.h>
#include <string.h>

#define LOAD(x) __atomic_load_n(&(x), __ATOMIC_SEQ_CST)
#define STORE(x, v) __atomic_store_n(&(x), (v), __ATOMIC_SEQ_CST)

void stbus_bridge_init(stbus_bridge_t *b, const stbus_end_t *host, const stbus_end_t *bus, int echo) {
    memset(b, 0, sizeof *b);
    b->host = *host;
    b->bus = *bus;
    b->echo = echo ? 1 : 0;
}

// The first reason wins; later ones (the other pump seeing the same hang-up) are dropped.
static int finish(stbus_bridge_t *b, int why, int err) {
    int expected = STBUS_BRIDGE_RUNNING;
    if (__atomic_compare_exchange_n(&b->end, &expected, why, 0, __ATOMIC_SEQ_CST, __ATOMIC_SEQ_CST)) {
        b->err = err;
    }
    STORE(b->stop, 1);
    return LOAD(b->end);
}

static int host_reason(int err) {
    if (err == STBUS_ERR_BREAK) {
        return STBUS_BRIDGE_BREAK;
    }
    if (err == EPIPE || err == ECONNRESET || err == EIO || err == ENOTCONN) {
        return STBUS_BRIDGE_HOST_CLOSED;
    }
    return STBUS_BRIDGE_HOST_ERROR;
}

void stbus_bridge_stop(stbus_bridge_t *b) {
    finish(b, STBUS_BRIDGE_STOPPED, 0);
}

int stbus_bridge_step(stbus_bridge_t *b, int to_bus, uint32_t timeout_us) {
    if (LOAD(b->stop)) {
        return finish(b, STBUS_BRIDGE_STOPPED, 0);
    }
    stbus_end_t *src = to_bus ? &b->host : &b->bus;
    stbus_end_t *dst = to_bus ? &b->bus : &b->host;
    uint8_t buf[STBUS_BRIDGE_CHUNK];
    size_t got = 0;
    int err = src->read_some(src->ctx, buf, sizeof buf, timeout_us, &got);
    if (got > sizeof buf) {
        got = sizeof buf;  // a misbehaving endpoint must not make us read past buf
    }
    // Bytes that arrived are forwarded even when the read also reported a hang-up:
    // a client's last packet still reaches the bus.
    size_t off = 0;
    if (!to_bus && b->echo && got > 0) {
        uint32_t pend = LOAD(b->echo_pending);
        while (pend > 0) {
            uint32_t take = pend < got ? pend : (uint32_t)got;
            if (__atomic_compare_exchange_n(&b->echo_pending, &pend, pend - take, 0,
                __ATOMIC_SEQ_CST, __ATOMIC_SEQ_CST)) {
                off = take;
                b->echo_dropped += take;
                break;
            }
        }
    }
    if (got > off) {
        size_t n = got - off;
        if (to_bus && b->echo) {
            __atomic_add_fetch(&b->echo_pending, (uint32_t)n, __ATOMIC_SEQ_CST);
        }
        int e = dst->send(dst->ctx, buf + off, n);
        if (e != 0) {
            return finish(b, to_bus ? STBUS_BRIDGE_BUS_ERROR : host_reason(e), e);
        }
        if (to_bus) {
            b->to_bus += (uint32_t)n;
        } else {
            b->to_host += (uint32_t)n;
        }
    }
    if (err != 0 && err != EINTR && err != EAGAIN) {
        return finish(b, to_bus ? host_reason(err) : STBUS_BRIDGE_BUS_ERROR, err);
    }
    return LOAD(b->end);
}

int stbus_bridge_pump(stbus_bridge_t *b, int to_bus) {
    int r;
    do {
        r = stbus_bridge_step(b, to_bus, STBUS_BRIDGE_SLICE_US);
    } while (r == STBUS_BRIDGE_RUNNING);
    return r;
}
