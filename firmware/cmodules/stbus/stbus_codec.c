// stbus.codec: the ST3215 codec with the Python codec's interface
// (lib/esp32motor/st3215/protocol.py), so the driver builds and parses through
// whichever one is present. Packets are built into the caller's buffer and
// replies parsed in place: nothing is allocated. Builders return the packet
// length or a negative E_* code (never raise for a bad id or size), as the
// Python twin does.
#include <stdint.h>
#include <string.h>

#include "py/runtime.h"

#include "stbus_core.h"

static uint8_t *out_buf(mp_obj_t o, size_t *cap) {
    mp_buffer_info_t b;
    mp_get_buffer_raise(o, &b, MP_BUFFER_WRITE);
    *cap = b.len;
    return b.buf;
}

// An int the Python twin would store as a byte: its low 8 bits (MicroPython's
// bytearray store does the same).
static uint8_t low8(mp_obj_t o) {
    return (uint8_t)(mp_obj_get_int(o) & 0xFF);
}

// An id the packet names: 0..0xFE, else the builders' E_ARG.
static bool get_id(mp_obj_t o, uint8_t *id) {
    mp_int_t v = mp_obj_get_int(o);
    if (v < 0 || v > STBUS_BROADCAST_ID) {
        return false;
    }
    *id = (uint8_t)v;
    return true;
}

static int32_t get_i32(mp_obj_t o) {
    mp_int_t v = mp_obj_get_int(o);
    return v > INT32_MAX ? INT32_MAX : (v < -INT32_MAX ? -INT32_MAX : (int32_t)v);
}

// ids (bytes, bytearray or a list/tuple of ints) into out; false if there are
// more than max. An id out of 0..255 becomes 0xFF, which the core refuses
// (E_ARG) after its space check, as the Python codec does.
static bool get_ids(mp_obj_t o, uint8_t *out, size_t max, size_t *n) {
    mp_buffer_info_t b;
    if (mp_get_buffer(o, &b, MP_BUFFER_READ)) {
        if (b.len > max) {
            return false;
        }
        memcpy(out, b.buf, b.len);
        *n = b.len;
        return true;
    }
    size_t k;
    mp_obj_t *items;
    mp_obj_get_array(o, &k, &items);
    if (k > max) {
        return false;
    }
    for (size_t i = 0; i < k; i++) {
        mp_int_t v = mp_obj_get_int(items[i]);
        out[i] = v < 0 || v > 255 ? 0xFF : (uint8_t)v;
    }
    *n = k;
    return true;
}

static mp_obj_t result(int r) {
    return MP_OBJ_NEW_SMALL_INT(r);
}

// build_ping(buf, id)
static mp_obj_t codec_build_ping(mp_obj_t buf, mp_obj_t id_in) {
    size_t cap;
    uint8_t *out = out_buf(buf, &cap);
    uint8_t id;
    return result(get_id(id_in, &id) ? stbus_build_ping(out, cap, id) : STBUS_E_ARG);
}
static MP_DEFINE_CONST_FUN_OBJ_2(codec_build_ping_obj, codec_build_ping);

// build_read(buf, id, addr, count)
static mp_obj_t codec_build_read(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    size_t cap;
    uint8_t *out = out_buf(args[0], &cap);
    uint8_t id;
    if (!get_id(args[1], &id)) {
        return result(STBUS_E_ARG);
    }
    return result(stbus_build_read(out, cap, id, low8(args[2]), low8(args[3])));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(codec_build_read_obj, 4, 4, codec_build_read);

// build_write_u8(buf, id, addr, value): one-byte WRITE (torque, lock, id, mode)
static mp_obj_t codec_build_write_u8(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    size_t cap;
    uint8_t *out = out_buf(args[0], &cap);
    uint8_t id;
    if (!get_id(args[1], &id)) {
        return result(STBUS_E_ARG);
    }
    uint8_t v = low8(args[3]);
    return result(stbus_build_write(out, cap, id, low8(args[2]), &v, 1));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(codec_build_write_u8_obj, 4, 4, codec_build_write_u8);

// build_move(buf, id, pos, speed, acc[, inst]): WritePosEx (inst REG_WRITE: RegWritePosEx)
static mp_obj_t codec_build_move(size_t n_args, const mp_obj_t *args) {
    size_t cap;
    uint8_t *out = out_buf(args[0], &cap);
    uint8_t id;
    if (!get_id(args[1], &id)) {
        return result(STBUS_E_ARG);
    }
    uint8_t p[1 + STBUS_MOVE_LEN];
    p[0] = STBUS_MOVE_ADDR;
    stbus_move_payload(p + 1, get_i32(args[2]), get_i32(args[3]), low8(args[4]));
    uint8_t inst = n_args > 5 ? low8(args[5]) : STBUS_INST_WRITE;
    return result(stbus_build(out, cap, id, inst, p, sizeof p));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(codec_build_move_obj, 5, 6, codec_build_move);

// build_sync_move(buf, moves): one SYNC_WRITE of WritePosEx rows, moves a list
// of (id, pos, speed, acc)
static mp_obj_t codec_build_sync_move(mp_obj_t buf, mp_obj_t moves_in) {
    size_t cap;
    uint8_t *out = out_buf(buf, &cap);
    size_t k;
    mp_obj_t *moves;
    mp_obj_get_array(moves_in, &k, &moves);
    const size_t max = (STBUS_MAX_PARAMS - 2) / (STBUS_MOVE_LEN + 1);
    if (k == 0 || k > max) {
        return result(STBUS_E_ARG);
    }
    uint8_t ids[(STBUS_MAX_PARAMS - 2) / (STBUS_MOVE_LEN + 1)];
    uint8_t rows[sizeof ids * STBUS_MOVE_LEN];
    for (size_t i = 0; i < k; i++) {
        size_t n;
        mp_obj_t *m;
        mp_obj_get_array(moves[i], &n, &m);
        if (n != 4) {
            mp_raise_TypeError(MP_ERROR_TEXT("a move is (id, pos, speed, acc)"));
        }
        mp_int_t id = mp_obj_get_int(m[0]);
        ids[i] = id < 0 || id > STBUS_MAX_ID ? 0xFF : (uint8_t)id;  // refused after the space check
        stbus_move_payload(rows + i * STBUS_MOVE_LEN, get_i32(m[1]), get_i32(m[2]), low8(m[3]));
    }
    return result(stbus_build_sync_write(out, cap, STBUS_MOVE_ADDR, STBUS_MOVE_LEN, ids, k, rows));
}
static MP_DEFINE_CONST_FUN_OBJ_2(codec_build_sync_move_obj, codec_build_sync_move);

// build_sync_write(buf, addr, data_len, ids, data)
static mp_obj_t codec_build_sync_write(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    size_t cap;
    uint8_t *out = out_buf(args[0], &cap);
    uint8_t ids[STBUS_MAX_PARAMS];
    size_t k;
    mp_int_t dlen = mp_obj_get_int(args[2]);
    mp_buffer_info_t d;
    mp_get_buffer_raise(args[4], &d, MP_BUFFER_READ);
    if (dlen < 0 || dlen > 255 || !get_ids(args[3], ids, sizeof ids, &k) || d.len != k * (size_t)dlen) {
        return result(STBUS_E_ARG);
    }
    return result(stbus_build_sync_write(out, cap, low8(args[1]), (uint8_t)dlen, ids, k, d.buf));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(codec_build_sync_write_obj, 5, 5, codec_build_sync_write);

// build_sync_read(buf, addr, data_len, ids)
static mp_obj_t codec_build_sync_read(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    size_t cap;
    uint8_t *out = out_buf(args[0], &cap);
    uint8_t ids[STBUS_MAX_PARAMS];
    size_t k;
    if (!get_ids(args[3], ids, sizeof ids, &k)) {
        return result(STBUS_E_ARG);
    }
    return result(stbus_build_sync_read(out, cap, low8(args[1]), low8(args[2]), ids, k));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(codec_build_sync_read_obj, 4, 4, codec_build_sync_read);

static size_t in_buf(mp_obj_t o, mp_obj_t n_in, const uint8_t **p) {
    mp_buffer_info_t b;
    mp_get_buffer_raise(o, &b, MP_BUFFER_READ);
    mp_int_t n = mp_obj_get_int(n_in);
    if (n < 0 || (size_t)n > b.len) {
        mp_raise_ValueError(MP_ERROR_TEXT("n must be 0..len(buf)"));
    }
    *p = b.buf;
    return (size_t)n;
}

// parse_status(buf, n, expect_id=-1, expect_params=-1, st=None, start=0): the
// first valid status packet in buf[start:n]; returns the offset one past it
// or an E_* code. st (a list of 5) gets [start, id, error, params offset, count].
static mp_obj_t codec_parse_status(size_t n_args, const mp_obj_t *args) {
    const uint8_t *buf;
    size_t n = in_buf(args[0], args[1], &buf);
    int id = n_args > 2 ? (int)mp_obj_get_int(args[2]) : -1;
    int np = n_args > 3 ? (int)mp_obj_get_int(args[3]) : -1;
    mp_obj_t st_in = n_args > 4 ? args[4] : mp_const_none;
    mp_int_t start = n_args > 5 ? mp_obj_get_int(args[5]) : 0;
    if (start < 0) {
        mp_raise_ValueError(MP_ERROR_TEXT("start must be >= 0"));
    }
    if ((size_t)start >= n) {
        return result(STBUS_E_NONE);
    }
    stbus_status_t st;
    int r = stbus_parse_status(buf + start, n - (size_t)start, id, np, &st);
    if (r < 0) {
        return result(r);
    }
    if (st_in != mp_const_none) {
        size_t len;
        mp_obj_t *items;
        mp_obj_list_get(st_in, &len, &items);
        if (len < 5) {
            mp_raise_ValueError(MP_ERROR_TEXT("st must be a list of 5"));
        }
        size_t at = (size_t)start + st.start;
        items[0] = MP_OBJ_NEW_SMALL_INT(at);
        items[1] = MP_OBJ_NEW_SMALL_INT(st.id);
        items[2] = MP_OBJ_NEW_SMALL_INT(st.error);
        items[3] = MP_OBJ_NEW_SMALL_INT(at + 5);
        items[4] = MP_OBJ_NEW_SMALL_INT(st.n_params);
    }
    return result(r + (int)start);
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(codec_parse_status_obj, 2, 6, codec_parse_status);

// parse_sync_offsets(buf, n, ids, data_len, offs): the replies to
// SYNC_READ(ids, data_len) located in place; offs (a list of at least
// len(ids)) gets each reply's params offset, -1 where an id did not answer.
// Returns how many answered.
static mp_obj_t codec_parse_sync_offsets(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    const uint8_t *buf;
    size_t n = in_buf(args[0], args[1], &buf);
    uint8_t ids[STBUS_MAX_PARAMS];
    size_t k;
    if (!get_ids(args[2], ids, sizeof ids, &k)) {
        mp_raise_ValueError(MP_ERROR_TEXT("bad ids"));
    }
    mp_int_t dlen = mp_obj_get_int(args[3]);
    size_t len;
    mp_obj_t *items;
    mp_obj_list_get(args[4], &len, &items);
    if (dlen < 0 || dlen > STBUS_MAX_PARAMS || len < k) {
        mp_raise_ValueError(MP_ERROR_TEXT("bad data_len or offs too short"));
    }
    int offs[STBUS_MAX_PARAMS];
    int r = stbus_parse_sync_offsets(buf, n, ids, k, (uint8_t)dlen, offs);
    for (size_t j = 0; j < k; j++) {
        items[j] = MP_OBJ_NEW_SMALL_INT(offs[j]);
    }
    return result(r);
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(codec_parse_sync_offsets_obj, 5, 5, codec_parse_sync_offsets);

static const mp_rom_map_elem_t codec_globals_table[] = {
    { MP_ROM_QSTR(MP_QSTR___name__), MP_ROM_QSTR(MP_QSTR_codec) },
    { MP_ROM_QSTR(MP_QSTR_build_ping), MP_ROM_PTR(&codec_build_ping_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_read), MP_ROM_PTR(&codec_build_read_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_write_u8), MP_ROM_PTR(&codec_build_write_u8_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_move), MP_ROM_PTR(&codec_build_move_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_sync_move), MP_ROM_PTR(&codec_build_sync_move_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_sync_write), MP_ROM_PTR(&codec_build_sync_write_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_sync_read), MP_ROM_PTR(&codec_build_sync_read_obj) },
    { MP_ROM_QSTR(MP_QSTR_parse_status), MP_ROM_PTR(&codec_parse_status_obj) },
    { MP_ROM_QSTR(MP_QSTR_parse_sync_offsets), MP_ROM_PTR(&codec_parse_sync_offsets_obj) },
};
static MP_DEFINE_CONST_DICT(codec_globals, codec_globals_table);

// Reached as stbus.codec (stbus_bindings.c lists it).
const mp_obj_module_t stbus_codec_module = {
    .base = { &mp_type_module },
    .globals = (mp_obj_dict_t *)&codec_globals,
};
