// Port-independent request/reply transaction over the stbus_uart_* layer.
#include "stbus_port.h"

#include <errno.h>
#include <limits.h>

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

// Read (or with buf == NULL, discard) up to n bytes within timeout_us. Always polls
// at least once, so already-buffered bytes are taken even with a zero timeout.
static int read_for(stbus_uart_t *u, uint8_t *buf, size_t n, uint32_t timeout_us,
    const stbus_hooks_t *h, size_t *got) {
    uint8_t scratch[32];
    uint64_t t0 = stbus_ticks_us();
    *got = 0;
    for (;;) {
        uint64_t el = stbus_ticks_us() - t0;
        uint64_t left = el >= timeout_us ? 0 : timeout_us - el;
        uint32_t slice = left > STBUS_SLICE_US ? STBUS_SLICE_US : (uint32_t)left;
        uint8_t *dst = buf != NULL ? buf + *got : scratch;
        size_t want = n - *got;
        if (buf == NULL && want > sizeof scratch) {
            want = sizeof scratch;
        }
        size_t k = 0;
        hook_begin(h);
        int err = stbus_uart_read(u, dst, want, slice, &k);
        hook_end(h);
        *got += k;
        if (err != 0 && err != EINTR) {
            return err;
        }
        if (*got >= n || left == 0) {
            return 0;
        }
    }
}

int stbus_transact(stbus_uart_t *u, const uint8_t *tx, size_t tx_len, uint8_t *rx,
    size_t rx_max, uint32_t timeout_us, int echo, const stbus_hooks_t *hooks) {
    if (u == NULL || u->handle < 0) {
        return -EBADF;
    }
    if ((tx_len > 0 && tx == NULL) || (rx_max > 0 && rx == NULL) || rx_max > (size_t)INT_MAX) {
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
    size_t got = 0;
    if (echo && tx_len > 0) {
        err = read_for(u, NULL, tx_len, timeout_us, hooks, &got);
        if (err != 0) {
            return -err;
        }
        if (got < tx_len) {
            return 0;  // the echo never completed, so no reply can follow it
        }
    }
    if (rx_max == 0) {
        return 0;
    }
    err = read_for(u, rx, rx_max, timeout_us, hooks, &got);
    if (err != 0) {
        return -err;
    }
    return (int)got;
}
