// Port-independent request/reply transaction over the stbus_uart_* layer.
#include "stbus_port.h"

#include <errno.h>
#include <limits.h>
#include <string.h>

static void hook_begin(const stbus_hooks_t *h) {
    if (h != NULL && h->wait_begin != NULL) {
        h->wait_begin(h->ctx);
    }
}

// May not return: MicroPython raises KeyboardInterrupt from here. Nothing is held
// across it, so that is safe.
static void hook_end(const stbus_hooks_t *h) {
    if (h != NULL && h->wait_end != NULL) {
        h->wait_end(h->ctx);
    }
}

int stbus_begin(stbus_uart_t *u, const uint8_t *tx, size_t tx_len, uint8_t *rx,
    size_t rx_max, uint32_t timeout_us, int echo, stbus_pending_t *p, const stbus_hooks_t *hooks) {
    if (u == NULL || u->handle < 0) {
        return -EBADF;
    }
    if (p == NULL || (tx_len > 0 && tx == NULL) || (rx_max > 0 && rx == NULL) || rx_max > (size_t)INT_MAX) {
        return -EINVAL;
    }
    hook_begin(hooks);
    int err = stbus_uart_flush_input(u);  // a late reply to an earlier request
    if (err == 0 && tx_len > 0) {
        err = stbus_uart_write(u, tx, tx_len);
    }
    hook_end(hooks);
    if (err != 0) {
        return -err;
    }
    p->rx = rx;
    p->rx_max = rx_max;
    p->got = 0;
    p->skip = echo ? tx_len : 0;
    p->tx = tx;
    p->tx_len = tx_len;
    p->timeout_us = timeout_us;
    p->t0 = stbus_ticks_us();
    return 0;
}

// Always reads at least once, so bytes already buffered count even with a zero
// timeout or slice.
int stbus_step(stbus_uart_t *u, stbus_pending_t *p, uint32_t slice_us, const stbus_hooks_t *hooks) {
    if (u == NULL || u->handle < 0) {
        return -EBADF;
    }
    uint8_t scratch[32];
    uint64_t t1 = stbus_ticks_us();
    for (;;) {
        uint64_t now = stbus_ticks_us();
        uint64_t el = now - p->t0;
        uint64_t left = el >= p->timeout_us ? 0 : p->timeout_us - el;
        uint64_t used = now - t1;
        uint64_t room = used >= slice_us ? 0 : slice_us - used;
        uint32_t wait = (uint32_t)(left < room ? left : room);
        size_t want = p->skip > 0 ? p->skip : p->rx_max - p->got;
        if (p->skip > 0 && want > sizeof scratch) {
            want = sizeof scratch;
        }
        if (p->skip == 0 && want == 0) {
            return 1;
        }
        size_t k = 0;
        hook_begin(hooks);
        int err = stbus_uart_read(u, p->skip > 0 ? scratch : p->rx + p->got, want, wait, &k);
        hook_end(hooks);
        if (err != 0 && err != EINTR) {
            return -err;
        }
        if (p->skip > 0) {
            if (k > 0 && memcmp(scratch, p->tx + (p->tx_len - p->skip), k) != 0) {
                return 1;  // not our request (a late echo, a collision): no reply (got stays 0)
            }
            p->skip -= k;
            if (p->skip == 0) {
                p->t0 = stbus_ticks_us();  // the reply's timeout counts from the end of the echo
                continue;
            }
            if (k < want && left == 0) {
                return 1;  // the echo never completed, so no reply can follow it (got stays 0)
            }
        } else {
            p->got += k;
            if (p->got >= p->rx_max || (k < want && left == 0)) {
                return 1;
            }
        }
        if (k < want && wait == (uint32_t)room && err != EINTR) {
            return 0;  // the slice is used up, the reply still due
        }
    }
}

int stbus_transact(stbus_uart_t *u, const uint8_t *tx, size_t tx_len, uint8_t *rx,
    size_t rx_max, uint32_t timeout_us, int echo, const stbus_hooks_t *hooks) {
    stbus_pending_t p;
    int r = stbus_begin(u, tx, tx_len, rx, rx_max, timeout_us, echo, &p, hooks);
    while (r == 0) {
        r = stbus_step(u, &p, STBUS_SLICE_US, hooks);
    }
    return r < 0 ? r : (int)p.got;
}
