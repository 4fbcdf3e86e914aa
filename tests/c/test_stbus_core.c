// Golden vectors and fuzzing for stbus_core, meant to run under ASan/UBSan or valgrind.
// Every buffer handed to the codec is malloc'd at its exact size, so an out-of-bounds
// access is caught. Ends with the line "N passed, N failed".
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "st3215_vectors.h"
#include "stbus_core.h"

static int passed, failed;

#define CHECK(cond, ...) do { \
        if (cond) { passed++; } else { \
            failed++; printf("FAIL %s:%d: ", __FILE__, __LINE__); printf(__VA_ARGS__); printf("\n"); } \
} while (0)

static uint8_t *dup_exact(const uint8_t *p, size_t n) {
    uint8_t *b = malloc(n ? n : 1);
    if (b == NULL) {
        abort();
    }
    if (n) {
        memcpy(b, p, n);
    }
    return b;
}

static void expect_packet(const char *what, const tx_case_t *c, uint8_t *out, int n) {
    CHECK(n == (int)c->n_golden && memcmp(out, c->golden, c->n_golden) == 0,
        "%s: %s built %d bytes, not the golden packet", c->name, what, n);
}

static void test_tx(const tx_case_t *c) {
    size_t cap = c->n_golden;
    uint8_t *out = malloc(cap);
    int n;

    n = stbus_build(out, cap, c->id, c->inst, c->params, c->n_params);
    expect_packet("stbus_build", c, out, n);
    CHECK(stbus_build(out, cap - 1, c->id, c->inst, c->params, c->n_params) == STBUS_E_SPACE,
        "%s: one byte short must be E_SPACE", c->name);

    const uint8_t *p = c->params;
    uint8_t mv[STBUS_MOVE_LEN];
    switch (c->inst) {
        case STBUS_INST_PING:
            expect_packet("ping", c, out, stbus_build_ping(out, cap, c->id));
            break;
        case STBUS_INST_READ:
            expect_packet("read", c, out, stbus_build_read(out, cap, c->id, p[0], p[1]));
            break;
        case STBUS_INST_WRITE:
            expect_packet("write", c, out, stbus_build_write(out, cap, c->id, p[0], p + 1, c->n_params - 1));
            if (c->is_move) {
                n = stbus_build_move(out, cap, c->id, c->move[0], c->move[1], (uint8_t)c->move[2]);
                expect_packet("move", c, out, n);
            }
            break;
        case STBUS_INST_REG_WRITE:
            expect_packet("reg_write", c, out, stbus_build_reg_write(out, cap, c->id, p[0], p + 1, c->n_params - 1));
            if (c->is_move) {
                stbus_move_payload(mv, c->move[0], c->move[1], (uint8_t)c->move[2]);
                expect_packet("reg_write move", c, out, stbus_build_reg_write(out, cap, c->id, STBUS_MOVE_ADDR, mv, sizeof mv));
            }
            break;
        case STBUS_INST_ACTION:
            expect_packet("action", c, out, stbus_build_action(out, cap, c->id));
            break;
        case STBUS_INST_SYNC_WRITE: {
            n = stbus_build_sync_write(out, cap, c->sync_addr, c->sync_len, c->sync_ids, c->n_sync_ids, c->sync_data);
            expect_packet("sync_write", c, out, n);
            if (c->n_sync_moves == c->n_sync_ids && c->sync_len == STBUS_MOVE_LEN) {
                uint8_t *rows = malloc(c->n_sync_ids * STBUS_MOVE_LEN);
                for (size_t k = 0; k < c->n_sync_ids; k++) {
                    stbus_move_payload(rows + k * STBUS_MOVE_LEN, c->sync_moves[k][0], c->sync_moves[k][1],
                        (uint8_t)c->sync_moves[k][2]);
                }
                n = stbus_build_sync_write(out, cap, c->sync_addr, c->sync_len, c->sync_ids, c->n_sync_ids, rows);
                expect_packet("sync_write of moves", c, out, n);
                free(rows);
            }
            break;
        }
        case STBUS_INST_SYNC_READ:
            n = stbus_build_sync_read(out, cap, c->sync_addr, c->sync_len, c->sync_ids, c->n_sync_ids);
            expect_packet("sync_read", c, out, n);
            break;
        default:
            CHECK(0, "%s: unknown instruction 0x%02X", c->name, c->inst);
    }
    free(out);
}

static int reason_code(const char *fail) {
    if (strcmp(fail, "CHECKSUM") == 0) {
        return STBUS_E_CHECKSUM;
    }
    return STBUS_E_NONE;
}

// A packet the parser returned must be a genuine one in buf.
static int genuine(const uint8_t *buf, size_t n, const stbus_status_t *st, int end) {
    size_t s = st->start;
    return end > 0 && (size_t)end <= n && s + 6 + st->n_params == (size_t)end
           && buf[s] == 0xFF && buf[s + 1] == 0xFF && buf[s + 2] == st->id
           && buf[s + 3] == st->n_params + 2 && buf[s + 4] == st->error
           && st->params == buf + s + 5
           && stbus_checksum(buf + s + 2, st->n_params + 3u) == buf[end - 1];
}

static void test_rx(const rx_case_t *c) {
    uint8_t *buf = dup_exact(c->buf, c->n);
    if (c->is_sync) {
        size_t ni = c->n_sync_ids;
        uint8_t *data = malloc(ni * c->sync_len), *err = malloc(ni), *found = malloc(ni);
        int r = stbus_parse_sync_read(buf, c->n, c->sync_ids, ni, c->sync_len, data, err, found);
        CHECK(r == (int)c->n_replies, "%s: sync read found %d, want %zu", c->name, r, c->n_replies);
        for (size_t k = 0; k < ni; k++) {
            const reply_t *want = NULL;
            for (size_t j = 0; j < c->n_replies; j++) {
                if (c->replies[j].id == c->sync_ids[k]) {
                    want = &c->replies[j];
                }
            }
            CHECK(found[k] == (want != NULL), "%s: id %d found=%d", c->name, c->sync_ids[k], found[k]);
            if (want && found[k]) {
                CHECK(err[k] == want->error && memcmp(data + k * c->sync_len, want->params, c->sync_len) == 0,
                    "%s: id %d data differs", c->name, c->sync_ids[k]);
            }
        }
        // The same replies located in place: offsets into buf, error byte before them.
        int *offs = malloc((ni ? ni : 1) * sizeof(int));
        r = stbus_parse_sync_offsets(buf, c->n, c->sync_ids, ni, c->sync_len, offs);
        CHECK(r == (int)c->n_replies, "%s: sync offsets found %d, want %zu", c->name, r, c->n_replies);
        for (size_t k = 0; k < ni; k++) {
            CHECK((offs[k] >= 0) == (found[k] != 0), "%s: id %d offset %d", c->name, c->sync_ids[k], offs[k]);
            if (offs[k] > 0 && found[k]) {
                CHECK(buf[offs[k] - 1] == err[k] && memcmp(buf + offs[k], data + k * c->sync_len, c->sync_len) == 0,
                    "%s: id %d offset points elsewhere", c->name, c->sync_ids[k]);
            }
        }
        free(offs);
        free(data);
        free(err);
        free(found);
    } else {
        size_t off = 0, k = 0;
        stbus_status_t st;
        int r;
        while ((r = stbus_parse_status(buf + off, c->n - off, c->expect_id, c->expect_params, &st)) > 0) {
            CHECK(genuine(buf + off, c->n - off, &st, r), "%s: parsed packet not genuine", c->name);
            CHECK(k < c->n_replies, "%s: more replies than expected", c->name);
            if (k < c->n_replies) {
                const reply_t *w = &c->replies[k];
                CHECK(st.id == w->id && st.error == w->error && st.n_params == w->n_params
                    && memcmp(st.params, w->params, w->n_params) == 0, "%s: reply %zu differs", c->name, k);
            }
            k++;
            off += (size_t)r;
        }
        CHECK(k == c->n_replies, "%s: got %zu replies, want %zu", c->name, k, c->n_replies);
        if (c->fail[0]) {
            CHECK(r == reason_code(c->fail), "%s: reason %d, want %s", c->name, r, c->fail);
        }
    }
    // Every truncation: in bounds, and never a packet that is not there.
    for (size_t t = 0; t < c->n; t++) {
        uint8_t *b = dup_exact(c->buf, t);
        stbus_status_t st;
        int r = stbus_parse_status(b, t, c->expect_id, c->expect_params, &st);
        CHECK(r < 0 || genuine(b, t, &st, r), "%s: truncated to %zu gave a bad packet", c->name, t);
        free(b);
    }
    free(buf);
}

static void test_sign_magnitude(void) {
    CHECK(stbus_sm_encode(-100, 15) == 0x8064, "encode -100");
    CHECK(stbus_sm_encode(4095, 15) == 0x0FFF && stbus_sm_encode(-4095, 15) == 0x8FFF, "encode 4095");
    CHECK(stbus_sm_encode(0, 15) == 0 && stbus_sm_encode(-0, 15) == 0, "encode 0");
    CHECK(stbus_sm_encode(-2147483647 - 1, 15) == 0xFFFF, "encode INT32_MIN saturates");
    CHECK(stbus_sm_encode(100000, 15) == 0x7FFF, "encode saturates");
    CHECK(stbus_sm_decode(0x8064, 15) == -100 && stbus_sm_decode(0x0800, 15) == 2048, "decode pos");
    CHECK(stbus_sm_decode(0x812C, 15) == -300, "decode speed");
    CHECK(stbus_sm_decode(0x0464, 10) == -100, "decode load bit 10");
    CHECK(stbus_sm_decode(0x0864, 11) == -100, "decode offset bit 11");
    CHECK(stbus_sm_decode(0x8000, 15) == 0, "negative zero");
    static const unsigned bits[] = {10, 11, 15};
    int ok = 1;
    for (size_t b = 0; b < 3; b++) {
        int32_t max = (1 << bits[b]) - 1;
        for (int32_t v = -max; v <= max; v++) {
            ok &= stbus_sm_decode(stbus_sm_encode(v, bits[b]), bits[b]) == v;
        }
    }
    CHECK(ok, "round trip");
}

static void test_bad_args(void) {
    uint8_t out[300], ids[300], data[300] = {0};
    for (int i = 0; i < 300; i++) {
        ids[i] = (uint8_t)(i % 200);
    }
    CHECK(stbus_build_ping(out, sizeof out, 0xFF) == STBUS_E_ARG, "id 0xFF");
    CHECK(stbus_build_ping(NULL, 10, 1) == STBUS_E_ARG, "NULL out");
    CHECK(stbus_build_write(out, sizeof out, 1, 0, data, 252) == 259, "largest write");
    CHECK(stbus_build_write(out, sizeof out, 1, 0, data, 253) == STBUS_E_ARG, "write too long");
    CHECK(stbus_build_sync_read(out, sizeof out, 56, 2, ids, 251) == 259, "largest sync read");
    CHECK(stbus_build_sync_read(out, sizeof out, 56, 2, ids, 252) == STBUS_E_ARG, "sync read too long");
    CHECK(stbus_build_sync_write(out, sizeof out, 41, 7, ids, 31, data) == 4 + 2 + 31 * 8 + 2, "largest sync write");
    CHECK(stbus_build_sync_write(out, sizeof out, 41, 7, ids, 32, data) == STBUS_E_ARG, "sync write too long");
    CHECK(stbus_build_sync_write(out, sizeof out, 41, 7, ids, 0, data) == STBUS_E_ARG, "sync write no ids");
    ids[0] = 0xFE;
    CHECK(stbus_build_sync_read(out, sizeof out, 56, 2, ids, 1) == STBUS_E_ARG, "broadcast id in a list");
    CHECK(stbus_parse_status(NULL, 0, -1, -1, NULL) == STBUS_E_NONE, "empty parse");
    CHECK(stbus_parse_sync_read(NULL, 0, NULL, 0, 2, NULL, NULL, NULL) == 0, "empty sync parse");
    CHECK(stbus_parse_sync_offsets(NULL, 0, NULL, 0, 2, NULL) == 0, "empty sync offsets");
    CHECK(stbus_parse_sync_offsets(NULL, 4, NULL, 0, 2, NULL) == STBUS_E_ARG, "sync offsets without a buffer");
}

static uint32_t rng = 12345;
static uint32_t next(void) {
    rng = rng * 1103515245u + 12345u;
    return rng >> 8;
}

// Random buffers with plenty of FF bytes and real packets mixed in.
static void test_fuzz(void) {
    int bad = 0;
    for (int it = 0; it < 20000; it++) {
        size_t n = next() % 300;
        uint8_t *b = malloc(n ? n : 1);
        for (size_t i = 0; i < n; i++) {
            uint32_t r = next() % 8;
            b[i] = r < 3 ? 0xFF : (r < 5 ? (uint8_t)(next() % 8) : (uint8_t)next());
        }
        if (n > 20 && next() % 2) {  // plant a valid status packet
            uint8_t params[8];
            uint8_t np = (uint8_t)(next() % 5);
            for (int i = 0; i < np; i++) {
                params[i] = (uint8_t)next();
            }
            size_t at = next() % (n - 12);
            int len = stbus_build(b + at, n - at, (uint8_t)(next() % 8), (uint8_t)(next() % 2), params, np);
            bad |= len < 0;
        }
        int eid = (int)(next() % 10) - 2, enp = (int)(next() % 6) - 2;
        size_t off = 0;
        stbus_status_t st;
        int r;
        while ((r = stbus_parse_status(b + off, n - off, eid, enp, &st)) > 0) {
            bad |= !genuine(b + off, n - off, &st, r);
            bad |= eid >= 0 && st.id != eid;
            bad |= enp >= 0 && st.n_params != enp;
            off += (size_t)r;
        }
        bad |= r > 0 || r < STBUS_E_CHECKSUM;
        uint8_t ids[4] = {1, 2, 3, 4}, data[4 * 2], err[4], found[4];
        int f = stbus_parse_sync_read(b, n, ids, 4, 2, data, err, found);
        bad |= f < 0 || f > 4;
        free(b);
    }
    CHECK(!bad, "fuzz");
}

int main(void) {
    for (size_t i = 0; i < sizeof TX_CASES / sizeof TX_CASES[0]; i++) {
        test_tx(&TX_CASES[i]);
    }
    for (size_t i = 0; i < sizeof RX_CASES / sizeof RX_CASES[0]; i++) {
        test_rx(&RX_CASES[i]);
    }
    test_sign_magnitude();
    test_bad_args();
    test_fuzz();
    printf("%d passed, %d failed\n", passed, failed);
    return failed != 0;
}
