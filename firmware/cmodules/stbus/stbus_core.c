// ST3215 packet codec. See stbus_core.h; protocol facts in the project docs.
#include "stbus_core.h"

#include <limits.h>
#include <string.h>

uint8_t stbus_checksum(const uint8_t *p, size_t n) {
    unsigned sum = 0;
    for (size_t i = 0; i < n; i++) {
        sum += p[i];
    }
    return (uint8_t)(~sum & 0xFFu);
}

// Header and LEN; the caller writes the params at out + 5.
static int begin(uint8_t *out, size_t cap, uint8_t id, uint8_t inst, size_t n_params) {
    if (out == NULL || id > STBUS_BROADCAST_ID || n_params > STBUS_MAX_PARAMS) {
        return STBUS_E_ARG;
    }
    if (cap < n_params + 6) {
        return STBUS_E_SPACE;
    }
    out[0] = 0xFF;
    out[1] = 0xFF;
    out[2] = id;
    out[3] = (uint8_t)(n_params + 2);
    out[4] = inst;
    return (int)(n_params + 6);
}

static int finish(uint8_t *out, int len) {
    out[len - 1] = stbus_checksum(out + 2, (size_t)len - 3);
    return len;
}

int stbus_build(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
    const uint8_t *params, size_t n_params) {
    if (n_params > 0 && params == NULL) {
        return STBUS_E_ARG;
    }
    int len = begin(out, cap, id, inst, n_params);
    if (len < 0) {
        return len;
    }
    if (n_params > 0) {
        memcpy(out + 5, params, n_params);
    }
    return finish(out, len);
}

int stbus_build_ping(uint8_t *out, size_t cap, uint8_t id) {
    return stbus_build(out, cap, id, STBUS_INST_PING, NULL, 0);
}

int stbus_build_read(uint8_t *out, size_t cap, uint8_t id, uint8_t addr, uint8_t len) {
    const uint8_t p[2] = {addr, len};
    return stbus_build(out, cap, id, STBUS_INST_READ, p, 2);
}

static int build_addr_data(uint8_t *out, size_t cap, uint8_t id, uint8_t inst, uint8_t addr,
    const uint8_t *data, size_t n) {
    if ((n > 0 && data == NULL) || n > STBUS_MAX_PARAMS - 1) {
        return STBUS_E_ARG;
    }
    int len = begin(out, cap, id, inst, n + 1);
    if (len < 0) {
        return len;
    }
    out[5] = addr;
    if (n > 0) {
        memcpy(out + 6, data, n);
    }
    return finish(out, len);
}

int stbus_build_write(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
    const uint8_t *data, size_t n) {
    return build_addr_data(out, cap, id, STBUS_INST_WRITE, addr, data, n);
}

int stbus_build_reg_write(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
    const uint8_t *data, size_t n) {
    return build_addr_data(out, cap, id, STBUS_INST_REG_WRITE, addr, data, n);
}

int stbus_build_action(uint8_t *out, size_t cap, uint8_t id) {
    return stbus_build(out, cap, id, STBUS_INST_ACTION, NULL, 0);
}

int stbus_build_sync_write(uint8_t *out, size_t cap, uint8_t addr, uint8_t data_len,
    const uint8_t *ids, size_t n_ids, const uint8_t *data) {
    if (ids == NULL || n_ids == 0 || data_len == 0 || data == NULL
        || n_ids > (STBUS_MAX_PARAMS - 2) / ((size_t)data_len + 1)) {
        return STBUS_E_ARG;
    }
    int len = begin(out, cap, STBUS_BROADCAST_ID, STBUS_INST_SYNC_WRITE,
        2 + n_ids * ((size_t)data_len + 1));
    if (len < 0) {
        return len;
    }
    out[5] = addr;
    out[6] = data_len;
    uint8_t *w = out + 7;
    for (size_t k = 0; k < n_ids; k++) {
        if (ids[k] > STBUS_MAX_ID) {
            return STBUS_E_ARG;
        }
        *w++ = ids[k];
        memcpy(w, data + k * data_len, data_len);
        w += data_len;
    }
    return finish(out, len);
}

int stbus_build_sync_read(uint8_t *out, size_t cap, uint8_t addr, uint8_t data_len,
    const uint8_t *ids, size_t n_ids) {
    if (ids == NULL || n_ids == 0 || data_len == 0 || n_ids > STBUS_MAX_PARAMS - 2) {
        return STBUS_E_ARG;
    }
    int len = begin(out, cap, STBUS_BROADCAST_ID, STBUS_INST_SYNC_READ, 2 + n_ids);
    if (len < 0) {
        return len;
    }
    out[5] = addr;
    out[6] = data_len;
    for (size_t k = 0; k < n_ids; k++) {
        if (ids[k] > STBUS_MAX_ID) {
            return STBUS_E_ARG;
        }
        out[7 + k] = ids[k];
    }
    return finish(out, len);
}

uint16_t stbus_sm_encode(int32_t value, unsigned sign_bit) {
    if (sign_bit > 15) {
        sign_bit = 15;
    }
    uint32_t max = (1u << sign_bit) - 1u;
    // Magnitude without overflowing on INT32_MIN.
    uint32_t mag = value < 0 ? 0u - (uint32_t)value : (uint32_t)value;
    if (mag > max) {
        mag = max;
    }
    if (value < 0 && mag != 0) {
        mag |= 1u << sign_bit;
    }
    return (uint16_t)mag;
}

int32_t stbus_sm_decode(uint16_t raw, unsigned sign_bit) {
    if (sign_bit > 15) {
        sign_bit = 15;
    }
    uint32_t bit = 1u << sign_bit;
    if (raw & bit) {
        return -(int32_t)(raw & ~bit);
    }
    return (int32_t)raw;
}

void stbus_move_payload(uint8_t out[STBUS_MOVE_LEN], int32_t pos, int32_t speed, uint8_t acc) {
    uint16_t p = stbus_sm_encode(pos, 15);
    uint16_t s = stbus_sm_encode(speed, 15);
    out[0] = acc;
    out[1] = (uint8_t)(p & 0xFF);
    out[2] = (uint8_t)(p >> 8);
    out[3] = 0;  // goal time: unused, speed rules
    out[4] = 0;
    out[5] = (uint8_t)(s & 0xFF);
    out[6] = (uint8_t)(s >> 8);
}

int stbus_build_move(uint8_t *out, size_t cap, uint8_t id, int32_t pos, int32_t speed, uint8_t acc) {
    uint8_t p[STBUS_MOVE_LEN];
    stbus_move_payload(p, pos, speed, acc);
    return stbus_build_write(out, cap, id, STBUS_MOVE_ADDR, p, sizeof p);
}

// Keep the most specific failure (the E_* codes are ordered, more negative = more specific).
static int worse(int reason, int seen) {
    return seen < reason ? seen : reason;
}

int stbus_parse_status(const uint8_t *buf, size_t n, int expect_id, int expect_params,
    stbus_status_t *st) {
    if (buf == NULL && n > 0) {
        return STBUS_E_ARG;
    }
    if (n > (size_t)INT_MAX) {
        n = (size_t)INT_MAX;  // the result must fit an int
    }
    int reason = STBUS_E_NONE;
    size_t i = 0;
    while (i + 1 < n) {
        if (buf[i] != 0xFF || buf[i + 1] != 0xFF) {
            i++;
            continue;
        }
        if (i + 4 > n) {  // not even ID and LEN yet
            reason = worse(reason, STBUS_E_INCOMPLETE);
            break;
        }
        uint8_t id = buf[i + 2];
        uint8_t len = buf[i + 3];
        if (id > STBUS_MAX_ID || len < 2
            || (expect_params >= 0 && len != expect_params + 2)) {
            // FF FF FF ... or a stray FF FF: resynchronise one byte on.
            reason = worse(reason, STBUS_E_LENGTH);
            i++;
            continue;
        }
        size_t end = i + 4 + len;  // one past the checksum
        if (end > n) {
            reason = worse(reason, STBUS_E_INCOMPLETE);
            i++;
            continue;
        }
        if (stbus_checksum(buf + i + 2, len + 1u) != buf[end - 1]) {
            reason = worse(reason, STBUS_E_CHECKSUM);
            i++;
            continue;
        }
        if (expect_id >= 0 && id != expect_id) {
            reason = worse(reason, STBUS_E_ID);
            i = end;  // a genuine packet for someone else: skip it whole
            continue;
        }
        if (st != NULL) {
            st->start = i;
            st->id = id;
            st->error = buf[i + 4];
            st->n_params = (uint8_t)(len - 2);
            st->params = buf + i + 5;
        }
        return (int)end;
    }
    return reason;
}

// The next reply to SYNC_READ(ids) from *pos on: its index in ids (searched from
// *next on, as replies come in list order) with st filled, or -1 at the end.
// A stray or duplicate reply is skipped.
static int next_sync_reply(const uint8_t *buf, size_t n, size_t *pos, const uint8_t *ids,
    size_t n_ids, size_t *next, uint8_t data_len, stbus_status_t *st) {
    while (*next < n_ids && *pos < n) {
        int r = stbus_parse_status(buf + *pos, n - *pos, -1, data_len, st);
        if (r <= 0) {
            return -1;
        }
        st->start += *pos;  // from the start of buf
        *pos += (size_t)r;
        size_t j = *next;
        while (j < n_ids && ids[j] != st->id) {
            j++;
        }
        if (j < n_ids) {
            *next = j + 1;
            return (int)j;
        }
    }
    return -1;
}

static int sync_args_ok(const uint8_t *buf, size_t n, const uint8_t *ids, size_t n_ids,
    uint8_t data_len, const void *out) {
    return !((buf == NULL && n > 0) || (n_ids > 0 && (ids == NULL || out == NULL))
        || data_len > STBUS_MAX_PARAMS);
}

int stbus_parse_sync_read(const uint8_t *buf, size_t n, const uint8_t *ids, size_t n_ids,
    uint8_t data_len, uint8_t *data, uint8_t *err, uint8_t *found) {
    if (!sync_args_ok(buf, n, ids, n_ids, data_len, found)) {
        return STBUS_E_ARG;
    }
    if (n > (size_t)INT_MAX) {
        n = (size_t)INT_MAX;
    }
    for (size_t k = 0; k < n_ids; k++) {
        found[k] = 0;
    }
    size_t pos = 0, next = 0;
    int count = 0, j;
    stbus_status_t st;
    while ((j = next_sync_reply(buf, n, &pos, ids, n_ids, &next, data_len, &st)) >= 0) {
        found[j] = 1;
        if (err != NULL) {
            err[j] = st.error;
        }
        if (data != NULL && data_len > 0) {
            memcpy(data + (size_t)j * data_len, st.params, data_len);
        }
        count++;
    }
    return count;
}

int stbus_parse_sync_offsets(const uint8_t *buf, size_t n, const uint8_t *ids, size_t n_ids,
    uint8_t data_len, int *offs) {
    if (!sync_args_ok(buf, n, ids, n_ids, data_len, offs)) {
        return STBUS_E_ARG;
    }
    if (n > (size_t)INT_MAX) {
        n = (size_t)INT_MAX;
    }
    for (size_t k = 0; k < n_ids; k++) {
        offs[k] = -1;
    }
    size_t pos = 0, next = 0;
    int count = 0, j;
    stbus_status_t st;
    while ((j = next_sync_reply(buf, n, &pos, ids, n_ids, &next, data_len, &st)) >= 0) {
        offs[j] = (int)(st.start + 5);
        count++;
    }
    return count;
}
