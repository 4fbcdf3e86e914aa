// MicroPython module `stbus`: Bus (servo serial link), MotorPWM, and codec helpers
// wrapping stbus_core. The hardware work is in stbus_esp32.c / stbus_posix.c.
#include <stdint.h>
#include <string.h>

#include "py/mperrno.h"
#include "py/mpthread.h"
#include "py/runtime.h"

#include "stbus_core.h"
#include "stbus_port.h"

#if defined(ESP_PLATFORM)
#define STBUS_DEFAULT_UART (2)
#endif

static uint8_t get_u8(mp_obj_t o) {
    mp_int_t v = mp_obj_get_int(o);
    if (v < 0 || v > 255) {
        mp_raise_ValueError(MP_ERROR_TEXT("value out of 0..255"));
    }
    return (uint8_t)v;
}

// Clamped: the sign-magnitude encoder saturates anyway.
static int32_t get_i32(mp_obj_t o) {
    mp_int_t v = mp_obj_get_int(o);
    return v > INT32_MAX ? INT32_MAX : (v < -INT32_MAX ? -INT32_MAX : (int32_t)v);
}

// ======== Bus ========

typedef struct {
    mp_obj_base_t base;
    mp_obj_t port;
    stbus_uart_t uart;
    uint32_t timeout_us;
    bool echo;
    bool busy;  // a transaction is in flight (GIL released, or started): refuse re-entry
    bool stepping;  // start() began one that poll() carries on
    stbus_pending_t pending;
    mp_obj_t rx_obj;  // start()'s rx and tx, kept alive until the transaction ends
    mp_obj_t tx_obj;
} stbus_bus_obj_t;

static void bus_wait_begin(void *ctx) {
    (void)ctx;
    MP_THREAD_GIL_EXIT();
}

static void bus_wait_end(void *ctx) {
    (void)ctx;
    MP_THREAD_GIL_ENTER();
    mp_handle_pending(MP_HANDLE_PENDING_CALLBACKS_AND_EXCEPTIONS);  // Ctrl-C
}

static const stbus_hooks_t bus_hooks = {bus_wait_begin, bus_wait_end, NULL};

static uint32_t get_timeout(mp_obj_t o) {
    mp_int_t us = mp_obj_get_int(o);
    if (us < 0 || us > 60000000) {
        mp_raise_ValueError(MP_ERROR_TEXT("timeout_us out of 0..60000000"));
    }
    return (uint32_t)us;
}

static mp_obj_t bus_make_new(const mp_obj_type_t *type, size_t n_args, size_t n_kw, const mp_obj_t *args) {
    enum { ARG_port, ARG_baudrate, ARG_tx, ARG_rx, ARG_echo, ARG_timeout_us };
    static const mp_arg_t allowed[] = {
        { MP_QSTR_port, MP_ARG_OBJ, {.u_obj = MP_OBJ_NULL} },
        { MP_QSTR_baudrate, MP_ARG_KW_ONLY | MP_ARG_INT, {.u_int = 1000000} },
        { MP_QSTR_tx, MP_ARG_KW_ONLY | MP_ARG_INT, {.u_int = 18} },
        { MP_QSTR_rx, MP_ARG_KW_ONLY | MP_ARG_INT, {.u_int = 19} },
        { MP_QSTR_echo, MP_ARG_KW_ONLY | MP_ARG_BOOL, {.u_bool = false} },
        { MP_QSTR_timeout_us, MP_ARG_KW_ONLY | MP_ARG_OBJ, {.u_obj = MP_OBJ_NEW_SMALL_INT(3000)} },
    };
    mp_arg_val_t a[MP_ARRAY_SIZE(allowed)];
    mp_arg_parse_all_kw_array(n_args, n_kw, args, MP_ARRAY_SIZE(allowed), allowed, a);
    if (a[ARG_baudrate].u_int <= 0) {
        mp_raise_ValueError(MP_ERROR_TEXT("bad baudrate"));
    }
    mp_obj_t port = a[ARG_port].u_obj;
    const char *path = NULL;
    int uart_num = -1;
    #if defined(ESP_PLATFORM)
    if (port == MP_OBJ_NULL) {
        port = MP_OBJ_NEW_SMALL_INT(STBUS_DEFAULT_UART);
    }
    uart_num = mp_obj_get_int(port);
    #else
    if (port == MP_OBJ_NULL || !mp_obj_is_str(port)) {
        mp_raise_TypeError(MP_ERROR_TEXT("port must be a device path"));
    }
    path = mp_obj_str_get_str(port);
    #endif
    uint32_t timeout_us = get_timeout(a[ARG_timeout_us].u_obj);

    stbus_bus_obj_t *self = mp_obj_malloc_with_finaliser(stbus_bus_obj_t, type);
    self->port = port;
    self->uart.handle = -1;
    self->timeout_us = timeout_us;
    self->echo = a[ARG_echo].u_bool;
    self->busy = false;
    self->stepping = false;
    self->rx_obj = MP_OBJ_NULL;
    self->tx_obj = MP_OBJ_NULL;
    int err = stbus_uart_open(&self->uart, path, uart_num, (uint32_t)a[ARG_baudrate].u_int,
        a[ARG_tx].u_int, a[ARG_rx].u_int);
    if (err != 0) {
        mp_raise_OSError(err);
    }
    return MP_OBJ_FROM_PTR(self);
}

static void bus_print(const mp_print_t *print, mp_obj_t self_in, mp_print_kind_t kind) {
    (void)kind;
    stbus_bus_obj_t *self = MP_OBJ_TO_PTR(self_in);
    mp_print_str(print, "Bus(");
    mp_obj_print_helper(print, self->port, PRINT_REPR);
    mp_printf(print, ", baudrate=%u, echo=%s, timeout_us=%u%s)", (unsigned)self->uart.baud, self->echo ? "True" : "False", (unsigned)self->timeout_us,
        self->uart.handle < 0 ? ", closed" : "");
}

// A closed bus, or one in a transaction, refuses another.
static void bus_claim(stbus_bus_obj_t *self) {
    if (self->uart.handle < 0) {
        mp_raise_OSError(MP_EBADF);
    }
    if (self->busy) {
        mp_raise_OSError(MP_EBUSY);
    }
    self->busy = true;
}

// transact's and start's (self, tx, rx, n), checked: -> n
static size_t get_txrx(const mp_obj_t *args, mp_buffer_info_t *tx, mp_buffer_info_t *rx) {
    mp_get_buffer_raise(args[1], tx, MP_BUFFER_READ);
    mp_get_buffer_raise(args[2], rx, MP_BUFFER_WRITE);
    mp_int_t n = mp_obj_get_int(args[3]);
    if (n < 0 || (size_t)n > rx->len) {
        mp_raise_ValueError(MP_ERROR_TEXT("n must be 0..len(rx)"));
    }
    return (size_t)n;
}

static int bus_run(stbus_bus_obj_t *self, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t n) {
    bus_claim(self);
    nlr_buf_t nlr;
    if (nlr_push(&nlr) != 0) {
        self->busy = false;  // KeyboardInterrupt or other exception while waiting
        nlr_jump(nlr.ret_val);
    }
    int r = stbus_transact(&self->uart, tx, tx_len, rx, n, self->timeout_us, self->echo, &bus_hooks);
    nlr_pop();
    self->busy = false;
    if (r < 0) {
        mp_raise_OSError(-r);
    }
    return r;
}

// transact(tx, rx, n) -> number of reply bytes stored in rx[0:...]
static mp_obj_t bus_transact(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    stbus_bus_obj_t *self = MP_OBJ_TO_PTR(args[0]);
    mp_buffer_info_t tx, rx;
    size_t n = get_txrx(args, &tx, &rx);
    return MP_OBJ_NEW_SMALL_INT(bus_run(self, tx.buf, tx.len, rx.buf, n));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(bus_transact_obj, 4, 4, bus_transact);

static mp_obj_t bus_write(mp_obj_t self_in, mp_obj_t tx_in) {
    mp_buffer_info_t tx;
    mp_get_buffer_raise(tx_in, &tx, MP_BUFFER_READ);
    bus_run(MP_OBJ_TO_PTR(self_in), tx.buf, tx.len, NULL, 0);
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_2(bus_write_obj, bus_write);

static void bus_end(stbus_bus_obj_t *self) {
    self->busy = false;
    self->stepping = false;
    self->rx_obj = MP_OBJ_NULL;
    self->tx_obj = MP_OBJ_NULL;
}

// start(tx, rx, n): flush stale input, write tx (returns once TX is done); poll()
// carries the reply on. rx must keep its size until poll() returned a count.
static mp_obj_t bus_start(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    stbus_bus_obj_t *self = MP_OBJ_TO_PTR(args[0]);
    mp_buffer_info_t tx, rx;
    size_t n = get_txrx(args, &tx, &rx);
    bus_claim(self);
    nlr_buf_t nlr;
    if (nlr_push(&nlr) != 0) {
        bus_end(self);  // KeyboardInterrupt while writing
        nlr_jump(nlr.ret_val);
    }
    int r = stbus_begin(&self->uart, tx.buf, tx.len, rx.buf, n, self->timeout_us, self->echo,
        &self->pending, &bus_hooks);
    nlr_pop();
    if (r < 0) {
        bus_end(self);
        mp_raise_OSError(-r);
    }
    self->stepping = true;
    self->rx_obj = args[2];
    self->tx_obj = args[1];
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(bus_start_obj, 4, 4, bus_start);

// poll([slice_us]) -> -1 while the reply is still due (waited at most slice_us,
// default 2000), else the reply bytes stored in rx: the transaction is over.
static mp_obj_t bus_poll(size_t n_args, const mp_obj_t *args) {
    stbus_bus_obj_t *self = MP_OBJ_TO_PTR(args[0]);
    uint32_t slice = n_args > 1 ? get_timeout(args[1]) : 2000;
    if (!self->stepping) {
        mp_raise_OSError(MP_EINVAL);
    }
    nlr_buf_t nlr;
    if (nlr_push(&nlr) != 0) {
        bus_end(self);
        nlr_jump(nlr.ret_val);
    }
    int r = stbus_step(&self->uart, &self->pending, slice, &bus_hooks);
    nlr_pop();
    if (r == 0) {
        return MP_OBJ_NEW_SMALL_INT(-1);
    }
    bus_end(self);
    if (r < 0) {
        mp_raise_OSError(-r);
    }
    return MP_OBJ_NEW_SMALL_INT((mp_int_t)self->pending.got);
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(bus_poll_obj, 1, 2, bus_poll);

static mp_obj_t bus_set_timeout(mp_obj_t self_in, mp_obj_t us) {
    stbus_bus_obj_t *self = MP_OBJ_TO_PTR(self_in);
    self->timeout_us = get_timeout(us);
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_2(bus_set_timeout_obj, bus_set_timeout);

void stbus_bridge_drop(stbus_uart_t *bus_uart);  // stbus_bridge_obj.c

static mp_obj_t bus_close(mp_obj_t self_in) {
    stbus_bus_obj_t *self = MP_OBJ_TO_PTR(self_in);
    stbus_bridge_drop(&self->uart);  // a bridge on this link stops first
    stbus_uart_close(&self->uart);
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_1(bus_close_obj, bus_close);

// Attributes timeout_us and echo, readable and writable; the rest from locals_dict.
static void bus_attr(mp_obj_t self_in, qstr attr, mp_obj_t *dest) {
    stbus_bus_obj_t *self = MP_OBJ_TO_PTR(self_in);
    if (attr != MP_QSTR_timeout_us && attr != MP_QSTR_echo) {
        dest[1] = MP_OBJ_SENTINEL;
        return;
    }
    if (dest[0] == MP_OBJ_NULL) {
        dest[0] = attr == MP_QSTR_echo ? mp_obj_new_bool(self->echo)
            : mp_obj_new_int_from_uint(self->timeout_us);
    } else if (dest[1] != MP_OBJ_NULL) {
        if (attr == MP_QSTR_echo) {
            self->echo = mp_obj_is_true(dest[1]);
        } else {
            self->timeout_us = get_timeout(dest[1]);
        }
        dest[0] = MP_OBJ_NULL;  // store done
    }
}

static const mp_rom_map_elem_t bus_locals_table[] = {
    { MP_ROM_QSTR(MP_QSTR_transact), MP_ROM_PTR(&bus_transact_obj) },
    { MP_ROM_QSTR(MP_QSTR_write), MP_ROM_PTR(&bus_write_obj) },
    { MP_ROM_QSTR(MP_QSTR_start), MP_ROM_PTR(&bus_start_obj) },
    { MP_ROM_QSTR(MP_QSTR_poll), MP_ROM_PTR(&bus_poll_obj) },
    { MP_ROM_QSTR(MP_QSTR_set_timeout), MP_ROM_PTR(&bus_set_timeout_obj) },
    { MP_ROM_QSTR(MP_QSTR_close), MP_ROM_PTR(&bus_close_obj) },
    { MP_ROM_QSTR(MP_QSTR___del__), MP_ROM_PTR(&bus_close_obj) },
};
static MP_DEFINE_CONST_DICT(bus_locals, bus_locals_table);

MP_DEFINE_CONST_OBJ_TYPE(
    stbus_type_bus, MP_QSTR_Bus, MP_TYPE_FLAG_NONE,
    make_new, bus_make_new,
    print, bus_print,
    attr, bus_attr,
    locals_dict, &bus_locals
    );

// ======== MotorPWM ========

typedef struct {
    mp_obj_base_t base;
    stbus_pwm_t pwm;
    stbus_motor_level_t levels[STBUS_PWM_MAX_CH];  // last applied (read back by levels())
    bool standby;
} stbus_motor_obj_t;

static mp_obj_t *get_triple(mp_obj_t o) {
    size_t n;
    mp_obj_t *items;
    mp_obj_get_array(o, &n, &items);
    if (n != 3) {
        mp_raise_ValueError(MP_ERROR_TEXT("expected 3 items"));
    }
    return items;
}

static int8_t check_pin(mp_int_t p, bool optional) {
    if (p < (optional ? -1 : 0) || p > 127) {
        mp_raise_ValueError(MP_ERROR_TEXT("bad pin"));
    }
    return (int8_t)p;
}

static mp_obj_t motor_make_new(const mp_obj_type_t *type, size_t n_args, size_t n_kw, const mp_obj_t *args) {
    enum { ARG_channels, ARG_freq, ARG_stby };
    static const mp_arg_t allowed[] = {
        { MP_QSTR_channels, MP_ARG_REQUIRED | MP_ARG_OBJ, {.u_obj = MP_OBJ_NULL} },
        { MP_QSTR_freq, MP_ARG_KW_ONLY | MP_ARG_INT, {.u_int = 20000} },
        { MP_QSTR_stby, MP_ARG_KW_ONLY | MP_ARG_INT, {.u_int = -1} },
    };
    mp_arg_val_t a[MP_ARRAY_SIZE(allowed)];
    mp_arg_parse_all_kw_array(n_args, n_kw, args, MP_ARRAY_SIZE(allowed), allowed, a);
    size_t n;
    mp_obj_t *chans;
    mp_obj_get_array(a[ARG_channels].u_obj, &n, &chans);
    if (n == 0 || n > STBUS_PWM_MAX_CH) {
        mp_raise_ValueError(MP_ERROR_TEXT("1..4 channels"));
    }
    if (a[ARG_freq].u_int <= 0 || a[ARG_freq].u_int > 1000000) {
        mp_raise_ValueError(MP_ERROR_TEXT("bad freq"));
    }
    stbus_pwm_t pwm;
    memset(&pwm, 0, sizeof pwm);
    for (size_t i = 0; i < n; i++) {
        mp_obj_t *t = get_triple(chans[i]);
        pwm.pins[i].pwm = check_pin(mp_obj_get_int(t[0]), false);
        pwm.pins[i].in1 = check_pin(mp_obj_get_int(t[1]), true);
        pwm.pins[i].in2 = check_pin(mp_obj_get_int(t[2]), true);
    }
    pwm.n = (uint8_t)n;
    pwm.freq = (uint32_t)a[ARG_freq].u_int;
    pwm.stby = check_pin(a[ARG_stby].u_int, true);

    stbus_motor_obj_t *self = mp_obj_malloc_with_finaliser(stbus_motor_obj_t, type);
    self->pwm = pwm;
    self->pwm.active = 0;
    memset(self->levels, 0, sizeof self->levels);
    self->standby = true;
    int err = stbus_pwm_init(&self->pwm);
    if (err != 0) {
        mp_raise_OSError(err);
    }
    return MP_OBJ_FROM_PTR(self);
}

static void motor_check(stbus_motor_obj_t *self) {
    if (!self->pwm.active) {
        mp_raise_OSError(MP_EBADF);
    }
}

// apply(levels): levels[i] = (duty_u16, in1, in2) for every channel, all at once.
static mp_obj_t motor_apply(mp_obj_t self_in, mp_obj_t levels_in) {
    stbus_motor_obj_t *self = MP_OBJ_TO_PTR(self_in);
    motor_check(self);
    size_t n;
    mp_obj_t *items;
    mp_obj_get_array(levels_in, &n, &items);
    if (n != self->pwm.n) {
        mp_raise_ValueError(MP_ERROR_TEXT("one level per channel"));
    }
    stbus_motor_level_t lv[STBUS_PWM_MAX_CH];
    for (size_t i = 0; i < n; i++) {  // validate everything before touching a pin
        mp_obj_t *t = get_triple(items[i]);
        mp_int_t d = mp_obj_get_int(t[0]);
        if (d < 0 || d > 65535) {
            mp_raise_ValueError(MP_ERROR_TEXT("duty out of 0..65535"));
        }
        lv[i].duty = (uint16_t)d;
        lv[i].in1 = mp_obj_is_true(t[1]);
        lv[i].in2 = mp_obj_is_true(t[2]);
    }
    int err = stbus_pwm_apply(&self->pwm, lv);
    if (err != 0) {
        mp_raise_OSError(err);
    }
    memcpy(self->levels, lv, n * sizeof lv[0]);
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_2(motor_apply_obj, motor_apply);

// standby(on): True = driver asleep (STBY low). standby() returns the state.
static mp_obj_t motor_standby(size_t n_args, const mp_obj_t *args) {
    stbus_motor_obj_t *self = MP_OBJ_TO_PTR(args[0]);
    if (n_args == 1) {
        return mp_obj_new_bool(self->standby);
    }
    motor_check(self);
    bool on = mp_obj_is_true(args[1]);
    int err = stbus_pwm_standby(&self->pwm, on);
    if (err != 0) {
        mp_raise_OSError(err);
    }
    self->standby = on;
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(motor_standby_obj, 1, 2, motor_standby);

static mp_obj_t motor_levels(mp_obj_t self_in) {
    stbus_motor_obj_t *self = MP_OBJ_TO_PTR(self_in);
    mp_obj_t out[STBUS_PWM_MAX_CH];
    for (size_t i = 0; i < self->pwm.n; i++) {
        mp_obj_t t[3] = {
            MP_OBJ_NEW_SMALL_INT(self->levels[i].duty),
            MP_OBJ_NEW_SMALL_INT(self->levels[i].in1),
            MP_OBJ_NEW_SMALL_INT(self->levels[i].in2),
        };
        out[i] = mp_obj_new_tuple(3, t);
    }
    return mp_obj_new_tuple(self->pwm.n, out);
}
static MP_DEFINE_CONST_FUN_OBJ_1(motor_levels_obj, motor_levels);

// LEDC channel per motor (ESP32), -1 each on the unix stand-in.
static mp_obj_t motor_ledc_channels(mp_obj_t self_in) {
    stbus_motor_obj_t *self = MP_OBJ_TO_PTR(self_in);
    mp_obj_t out[STBUS_PWM_MAX_CH];
    for (size_t i = 0; i < self->pwm.n; i++) {
        out[i] = MP_OBJ_NEW_SMALL_INT(self->pwm.ledc_ch[i]);
    }
    return mp_obj_new_tuple(self->pwm.n, out);
}
static MP_DEFINE_CONST_FUN_OBJ_1(motor_ledc_channels_obj, motor_ledc_channels);

static mp_obj_t motor_deinit(mp_obj_t self_in) {
    stbus_motor_obj_t *self = MP_OBJ_TO_PTR(self_in);
    stbus_pwm_deinit(&self->pwm);
    memset(self->levels, 0, sizeof self->levels);
    self->standby = true;
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_1(motor_deinit_obj, motor_deinit);

static const mp_rom_map_elem_t motor_locals_table[] = {
    { MP_ROM_QSTR(MP_QSTR_apply), MP_ROM_PTR(&motor_apply_obj) },
    { MP_ROM_QSTR(MP_QSTR_standby), MP_ROM_PTR(&motor_standby_obj) },
    { MP_ROM_QSTR(MP_QSTR_levels), MP_ROM_PTR(&motor_levels_obj) },
    { MP_ROM_QSTR(MP_QSTR_ledc_channels), MP_ROM_PTR(&motor_ledc_channels_obj) },
    { MP_ROM_QSTR(MP_QSTR_deinit), MP_ROM_PTR(&motor_deinit_obj) },
    { MP_ROM_QSTR(MP_QSTR___del__), MP_ROM_PTR(&motor_deinit_obj) },
};
static MP_DEFINE_CONST_DICT(motor_locals, motor_locals_table);

MP_DEFINE_CONST_OBJ_TYPE(
    stbus_type_motor, MP_QSTR_MotorPWM, MP_TYPE_FLAG_NONE,
    make_new, motor_make_new,
    locals_dict, &motor_locals
    );

// ======== codec helpers ========

static mp_obj_t packet(const uint8_t *buf, int n) {
    if (n < 0) {
        mp_raise_ValueError(MP_ERROR_TEXT("bad packet arguments"));
    }
    return mp_obj_new_bytes(buf, (size_t)n);
}

// ids as a buffer (bytes/bytearray) or a list/tuple of ints.
static size_t get_ids(mp_obj_t o, uint8_t *out, size_t max) {
    mp_buffer_info_t b;
    if (mp_get_buffer(o, &b, MP_BUFFER_READ)) {
        if (b.len > max) {
            mp_raise_ValueError(MP_ERROR_TEXT("too many ids"));
        }
        memcpy(out, b.buf, b.len);
        return b.len;
    }
    size_t n;
    mp_obj_t *items;
    mp_obj_get_array(o, &n, &items);
    if (n > max) {
        mp_raise_ValueError(MP_ERROR_TEXT("too many ids"));
    }
    for (size_t i = 0; i < n; i++) {
        out[i] = get_u8(items[i]);
    }
    return n;
}

static mp_obj_t mod_checksum(mp_obj_t buf_in) {
    mp_buffer_info_t b;
    mp_get_buffer_raise(buf_in, &b, MP_BUFFER_READ);
    return MP_OBJ_NEW_SMALL_INT(stbus_checksum(b.buf, b.len));
}
static MP_DEFINE_CONST_FUN_OBJ_1(mod_checksum_obj, mod_checksum);

static mp_obj_t mod_build_ping(mp_obj_t id) {
    uint8_t out[STBUS_MAX_PACKET];
    return packet(out, stbus_build_ping(out, sizeof out, get_u8(id)));
}
static MP_DEFINE_CONST_FUN_OBJ_1(mod_build_ping_obj, mod_build_ping);

static mp_obj_t mod_build_read(mp_obj_t id, mp_obj_t addr, mp_obj_t len) {
    uint8_t out[STBUS_MAX_PACKET];
    return packet(out, stbus_build_read(out, sizeof out, get_u8(id), get_u8(addr), get_u8(len)));
}
static MP_DEFINE_CONST_FUN_OBJ_3(mod_build_read_obj, mod_build_read);

static mp_obj_t mod_build_write(mp_obj_t id, mp_obj_t addr, mp_obj_t data) {
    uint8_t out[STBUS_MAX_PACKET];
    mp_buffer_info_t b;
    mp_get_buffer_raise(data, &b, MP_BUFFER_READ);
    return packet(out, stbus_build_write(out, sizeof out, get_u8(id), get_u8(addr), b.buf, b.len));
}
static MP_DEFINE_CONST_FUN_OBJ_3(mod_build_write_obj, mod_build_write);

static mp_obj_t mod_build_reg_write(mp_obj_t id, mp_obj_t addr, mp_obj_t data) {
    uint8_t out[STBUS_MAX_PACKET];
    mp_buffer_info_t b;
    mp_get_buffer_raise(data, &b, MP_BUFFER_READ);
    return packet(out, stbus_build_reg_write(out, sizeof out, get_u8(id), get_u8(addr), b.buf, b.len));
}
static MP_DEFINE_CONST_FUN_OBJ_3(mod_build_reg_write_obj, mod_build_reg_write);

static mp_obj_t mod_build_action(size_t n_args, const mp_obj_t *args) {
    uint8_t out[8];
    uint8_t id = n_args > 0 ? get_u8(args[0]) : STBUS_BROADCAST_ID;
    return packet(out, stbus_build_action(out, sizeof out, id));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(mod_build_action_obj, 0, 1, mod_build_action);

static mp_obj_t mod_move_payload(mp_obj_t pos, mp_obj_t speed, mp_obj_t acc) {
    uint8_t out[STBUS_MOVE_LEN];
    stbus_move_payload(out, get_i32(pos), get_i32(speed), get_u8(acc));
    return mp_obj_new_bytes(out, sizeof out);
}
static MP_DEFINE_CONST_FUN_OBJ_3(mod_move_payload_obj, mod_move_payload);

static mp_obj_t mod_build_move(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    uint8_t out[16];
    return packet(out, stbus_build_move(out, sizeof out, get_u8(args[0]),
        get_i32(args[1]), get_i32(args[2]), get_u8(args[3])));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(mod_build_move_obj, 4, 4, mod_build_move);

static mp_obj_t mod_build_sync_write(size_t n_args, const mp_obj_t *args) {
    (void)n_args;
    uint8_t out[STBUS_MAX_PACKET];
    uint8_t ids[STBUS_MAX_PARAMS];
    uint8_t dlen = get_u8(args[1]);
    size_t n = get_ids(args[2], ids, sizeof ids);
    mp_buffer_info_t b;
    mp_get_buffer_raise(args[3], &b, MP_BUFFER_READ);
    if (b.len != n * dlen) {
        mp_raise_ValueError(MP_ERROR_TEXT("data must be len(ids) * data_len bytes"));
    }
    return packet(out, stbus_build_sync_write(out, sizeof out, get_u8(args[0]), dlen, ids, n, b.buf));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(mod_build_sync_write_obj, 4, 4, mod_build_sync_write);

static mp_obj_t mod_build_sync_read(mp_obj_t addr, mp_obj_t dlen, mp_obj_t ids_in) {
    uint8_t out[STBUS_MAX_PACKET];
    uint8_t ids[STBUS_MAX_PARAMS];
    size_t n = get_ids(ids_in, ids, sizeof ids);
    return packet(out, stbus_build_sync_read(out, sizeof out, get_u8(addr), get_u8(dlen), ids, n));
}
static MP_DEFINE_CONST_FUN_OBJ_3(mod_build_sync_read_obj, mod_build_sync_read);

static unsigned get_sign_bit(size_t n_args, const mp_obj_t *args) {
    mp_int_t bit = n_args > 1 ? mp_obj_get_int(args[1]) : 15;
    if (bit < 1 || bit > 15) {
        mp_raise_ValueError(MP_ERROR_TEXT("sign bit 1..15"));
    }
    return (unsigned)bit;
}

static mp_obj_t mod_sm_encode(size_t n_args, const mp_obj_t *args) {
    return MP_OBJ_NEW_SMALL_INT(stbus_sm_encode(get_i32(args[0]), get_sign_bit(n_args, args)));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(mod_sm_encode_obj, 1, 2, mod_sm_encode);

static mp_obj_t mod_sm_decode(size_t n_args, const mp_obj_t *args) {
    mp_int_t raw = mp_obj_get_int(args[0]);
    if (raw < 0 || raw > 0xFFFF) {
        mp_raise_ValueError(MP_ERROR_TEXT("raw out of 0..65535"));
    }
    return MP_OBJ_NEW_SMALL_INT(stbus_sm_decode((uint16_t)raw, get_sign_bit(n_args, args)));
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(mod_sm_decode_obj, 1, 2, mod_sm_decode);

// parse_status(buf, id=-1, nparams=-1) -> (id, error, params, consumed), or a negative
// E_* code when no valid packet is found.
static mp_obj_t mod_parse_status(size_t n_args, const mp_obj_t *args) {
    mp_buffer_info_t b;
    mp_get_buffer_raise(args[0], &b, MP_BUFFER_READ);
    int id = n_args > 1 ? (int)mp_obj_get_int(args[1]) : -1;
    int np = n_args > 2 ? (int)mp_obj_get_int(args[2]) : -1;
    stbus_status_t st;
    int r = stbus_parse_status(b.buf, b.len, id, np, &st);
    if (r < 0) {
        return MP_OBJ_NEW_SMALL_INT(r);
    }
    mp_obj_t t[4] = {
        MP_OBJ_NEW_SMALL_INT(st.id), MP_OBJ_NEW_SMALL_INT(st.error),
        mp_obj_new_bytes(st.params, st.n_params), MP_OBJ_NEW_SMALL_INT(r),
    };
    return mp_obj_new_tuple(4, t);
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(mod_parse_status_obj, 1, 3, mod_parse_status);

// parse_sync_read(buf, ids, data_len) -> list aligned with ids: (error, data) or None.
static mp_obj_t mod_parse_sync_read(mp_obj_t buf_in, mp_obj_t ids_in, mp_obj_t dlen_in) {
    mp_buffer_info_t b;
    mp_get_buffer_raise(buf_in, &b, MP_BUFFER_READ);
    uint8_t ids[STBUS_MAX_PARAMS];
    size_t n = get_ids(ids_in, ids, sizeof ids);
    uint8_t dlen = get_u8(dlen_in);
    if (dlen > STBUS_MAX_PARAMS) {
        mp_raise_ValueError(MP_ERROR_TEXT("data_len too big"));
    }
    uint8_t err[STBUS_MAX_PARAMS], found[STBUS_MAX_PARAMS];
    uint8_t *data = m_new(uint8_t, n * dlen + 1);
    stbus_parse_sync_read(b.buf, b.len, ids, n, dlen, data, err, found);
    mp_obj_t list = mp_obj_new_list(n, NULL);
    for (size_t k = 0; k < n; k++) {
        mp_obj_t item = mp_const_none;
        if (found[k]) {
            mp_obj_t t[2] = {MP_OBJ_NEW_SMALL_INT(err[k]), mp_obj_new_bytes(data + k * dlen, dlen)};
            item = mp_obj_new_tuple(2, t);
        }
        mp_obj_list_store(list, MP_OBJ_NEW_SMALL_INT(k), item);
    }
    m_del(uint8_t, data, n * dlen + 1);
    return list;
}
static MP_DEFINE_CONST_FUN_OBJ_3(mod_parse_sync_read_obj, mod_parse_sync_read);

extern const mp_obj_module_t stbus_codec_module;  // stbus_codec.c
extern const mp_obj_type_t stbus_type_bridge;  // stbus_bridge_obj.c

// For stbus.Bridge: the link of an open Bus, marked busy while a bridge has it (so
// transactions raise EBUSY), or given back; NULL when it is no Bus, closed or busy.
stbus_uart_t *stbus_bus_claim(mp_obj_t bus_in, bool claim) {
    if (!mp_obj_is_type(bus_in, &stbus_type_bus)) {
        return NULL;
    }
    stbus_bus_obj_t *self = MP_OBJ_TO_PTR(bus_in);
    if (claim && (self->uart.handle < 0 || self->busy)) {
        return NULL;
    }
    self->busy = claim;
    return &self->uart;
}

static const mp_rom_map_elem_t stbus_globals_table[] = {
    { MP_ROM_QSTR(MP_QSTR___name__), MP_ROM_QSTR(MP_QSTR_stbus) },
    { MP_ROM_QSTR(MP_QSTR_Bus), MP_ROM_PTR(&stbus_type_bus) },
    { MP_ROM_QSTR(MP_QSTR_MotorPWM), MP_ROM_PTR(&stbus_type_motor) },
    { MP_ROM_QSTR(MP_QSTR_codec), MP_ROM_PTR(&stbus_codec_module) },
    { MP_ROM_QSTR(MP_QSTR_Bridge), MP_ROM_PTR(&stbus_type_bridge) },
    { MP_ROM_QSTR(MP_QSTR_checksum), MP_ROM_PTR(&mod_checksum_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_ping), MP_ROM_PTR(&mod_build_ping_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_read), MP_ROM_PTR(&mod_build_read_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_write), MP_ROM_PTR(&mod_build_write_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_reg_write), MP_ROM_PTR(&mod_build_reg_write_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_action), MP_ROM_PTR(&mod_build_action_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_move), MP_ROM_PTR(&mod_build_move_obj) },
    { MP_ROM_QSTR(MP_QSTR_move_payload), MP_ROM_PTR(&mod_move_payload_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_sync_write), MP_ROM_PTR(&mod_build_sync_write_obj) },
    { MP_ROM_QSTR(MP_QSTR_build_sync_read), MP_ROM_PTR(&mod_build_sync_read_obj) },
    { MP_ROM_QSTR(MP_QSTR_sm_encode), MP_ROM_PTR(&mod_sm_encode_obj) },
    { MP_ROM_QSTR(MP_QSTR_sm_decode), MP_ROM_PTR(&mod_sm_decode_obj) },
    { MP_ROM_QSTR(MP_QSTR_parse_status), MP_ROM_PTR(&mod_parse_status_obj) },
    { MP_ROM_QSTR(MP_QSTR_parse_sync_read), MP_ROM_PTR(&mod_parse_sync_read_obj) },
    { MP_ROM_QSTR(MP_QSTR_BROADCAST_ID), MP_ROM_INT(STBUS_BROADCAST_ID) },
    { MP_ROM_QSTR(MP_QSTR_E_NONE), MP_ROM_INT(STBUS_E_NONE) },
    { MP_ROM_QSTR(MP_QSTR_E_LENGTH), MP_ROM_INT(STBUS_E_LENGTH) },
    { MP_ROM_QSTR(MP_QSTR_E_INCOMPLETE), MP_ROM_INT(STBUS_E_INCOMPLETE) },
    { MP_ROM_QSTR(MP_QSTR_E_ID), MP_ROM_INT(STBUS_E_ID) },
    { MP_ROM_QSTR(MP_QSTR_E_CHECKSUM), MP_ROM_INT(STBUS_E_CHECKSUM) },
};
static MP_DEFINE_CONST_DICT(stbus_globals, stbus_globals_table);

const mp_obj_module_t stbus_user_cmodule = {
    .base = { &mp_type_module },
    .globals = (mp_obj_dict_t *)&stbus_globals,
};

MP_REGISTER_MODULE(MP_QSTR_stbus, stbus_user_cmodule);
