// stbus.Bridge: the servo-bus bridge (stbus_bridge.c) between a Bus and a host side,
// forwarding in the back end's threads/tasks with the VM out of the loop.
//   Bridge(bus, *, uart=-1, baudrate=1000000, sock=-1, path=None, echo=False)
//     uart   ESP32: the console UART (0), taken from the REPL at `baudrate` until stop()
//     sock   a connected socket's fileno(); the caller keeps and closes the socket
//     path   unix: a serial device or pty opened at `baudrate`
//   end() -> None while running, else "stopped", "host closed", "break", "host error"
//   or "bus error"; stop() ends it and gives the Bus back; counts() -> (to_bus, to_host)
// While a bridge runs the Bus refuses transactions (EBUSY), and closing it stops the bridge.
#include <stdint.h>
#include <string.h>

#include "py/mperrno.h"
#include "py/mpthread.h"
#include "py/runtime.h"

#include "stbus_bridge.h"

// stbus_bindings.c: a Bus's link, claimed (marked busy) or given back.
stbus_uart_t *stbus_bus_claim(mp_obj_t bus, bool claim);

enum { HOST_FD, HOST_CONSOLE, HOST_PATH };

typedef struct {
    mp_obj_base_t base;
    mp_obj_t bus;
    stbus_uart_t *bus_uart;  // NULL once stopped
    stbus_uart_t host;
    uint8_t host_kind;
    stbus_bridge_t b;
} stbus_bridge_obj_t;

#define MAX_ACTIVE (2)
static stbus_bridge_obj_t *s_active[MAX_ACTIVE];  // so that closing a Bus stops its bridge

// gil: release the GIL while the pumps finish (not from the finaliser, inside a collection).
static void bridge_finish(stbus_bridge_obj_t *self, bool gil) {
    if (self->bus_uart == NULL) {
        return;
    }
    if (gil) {
        MP_THREAD_GIL_EXIT();
    }
    stbus_bridge_join(&self->b);  // within a slice (20 ms)
    if (gil) {
        MP_THREAD_GIL_ENTER();
    }
    if (self->host_kind == HOST_CONSOLE) {
        stbus_console_release(&self->host);
    } else if (self->host_kind == HOST_PATH) {
        stbus_uart_close(&self->host);
    }
    for (int i = 0; i < MAX_ACTIVE; i++) {
        if (s_active[i] == self) {
            s_active[i] = NULL;
        }
    }
    self->bus_uart = NULL;
    stbus_bus_claim(self->bus, false);
}

// Called by Bus.close(): a bridge on that link stops first.
void stbus_bridge_drop(stbus_uart_t *bus_uart) {
    for (int i = 0; i < MAX_ACTIVE; i++) {
        if (s_active[i] != NULL && s_active[i]->bus_uart == bus_uart) {
            bridge_finish(s_active[i], false);  // maybe from the Bus finaliser
        }
    }
}

static mp_obj_t bridge_make_new(const mp_obj_type_t *type, size_t n_args, size_t n_kw, const mp_obj_t *args) {
    enum { ARG_bus, ARG_uart, ARG_baudrate, ARG_sock, ARG_path, ARG_echo };
    static const mp_arg_t allowed[] = {
        { MP_QSTR_bus, MP_ARG_REQUIRED | MP_ARG_OBJ, {.u_obj = MP_OBJ_NULL} },
        { MP_QSTR_uart, MP_ARG_KW_ONLY | MP_ARG_INT, {.u_int = -1} },
        { MP_QSTR_baudrate, MP_ARG_KW_ONLY | MP_ARG_INT, {.u_int = 1000000} },
        { MP_QSTR_sock, MP_ARG_KW_ONLY | MP_ARG_INT, {.u_int = -1} },
        { MP_QSTR_path, MP_ARG_KW_ONLY | MP_ARG_OBJ, {.u_obj = mp_const_none} },
        { MP_QSTR_echo, MP_ARG_KW_ONLY | MP_ARG_BOOL, {.u_bool = false} },
    };
    mp_arg_val_t a[MP_ARRAY_SIZE(allowed)];
    mp_arg_parse_all_kw_array(n_args, n_kw, args, MP_ARRAY_SIZE(allowed), allowed, a);
    int sides = (a[ARG_uart].u_int >= 0) + (a[ARG_sock].u_int >= 0) + (a[ARG_path].u_obj != mp_const_none);
    if (sides != 1) {
        mp_raise_ValueError(MP_ERROR_TEXT("give one of uart, sock, path"));
    }
    if (a[ARG_baudrate].u_int <= 0) {
        mp_raise_ValueError(MP_ERROR_TEXT("bad baudrate"));
    }
    int slot = -1;
    for (int i = 0; i < MAX_ACTIVE && slot < 0; i++) {
        if (s_active[i] == NULL) {
            slot = i;
        }
    }
    if (slot < 0) {
        mp_raise_OSError(MP_EBUSY);
    }
    stbus_uart_t *bu = stbus_bus_claim(a[ARG_bus].u_obj, true);
    if (bu == NULL) {
        mp_raise_OSError(MP_EBUSY);  // not an open Bus, or in a transaction or bridge
    }
    stbus_bridge_obj_t *self = mp_obj_malloc_with_finaliser(stbus_bridge_obj_t, type);
    self->bus = a[ARG_bus].u_obj;
    self->bus_uart = NULL;
    self->host.handle = -1;
    self->host.baud = (uint32_t)a[ARG_baudrate].u_int;
    stbus_end_t he, be;
    int err = 0;
    if (a[ARG_sock].u_int >= 0) {
        self->host_kind = HOST_FD;
        self->host.handle = (int)a[ARG_sock].u_int;
        stbus_end_socket(&he, &self->host);
    } else if (a[ARG_uart].u_int >= 0) {
        self->host_kind = HOST_CONSOLE;
        err = stbus_console_take(&he, &self->host, (int)a[ARG_uart].u_int, self->host.baud);
    } else {
        self->host_kind = HOST_PATH;
        err = stbus_uart_open(&self->host, mp_obj_str_get_str(a[ARG_path].u_obj), -1, self->host.baud, -1, -1);
        stbus_end_uart(&he, &self->host);
    }
    if (err == 0) {
        stbus_uart_flush_input(bu);  // a late reply to the firmware's last request is not the host's
        stbus_end_uart(&be, bu);
        stbus_bridge_init(&self->b, &he, &be, a[ARG_echo].u_bool);
        err = stbus_bridge_start(&self->b);
        if (err != 0) {
            if (self->host_kind == HOST_CONSOLE) {
                stbus_console_release(&self->host);
            } else if (self->host_kind == HOST_PATH) {
                stbus_uart_close(&self->host);
            }
        }
    }
    if (err != 0) {
        stbus_bus_claim(self->bus, false);
        mp_raise_OSError(err);
    }
    self->bus_uart = bu;
    s_active[slot] = self;
    return MP_OBJ_FROM_PTR(self);
}

static mp_obj_t bridge_end(mp_obj_t self_in) {
    stbus_bridge_obj_t *self = MP_OBJ_TO_PTR(self_in);
    static const char *const why[] = {NULL, "stopped", "host closed", "break", "host error", "bus error"};
    int e = __atomic_load_n(&self->b.end, __ATOMIC_SEQ_CST);
    if (e == STBUS_BRIDGE_RUNNING && self->bus_uart == NULL) {
        e = STBUS_BRIDGE_STOPPED;
    }
    if (e <= 0 || e >= (int)MP_ARRAY_SIZE(why)) {
        return mp_const_none;
    }
    return mp_obj_new_str(why[e], strlen(why[e]));
}
static MP_DEFINE_CONST_FUN_OBJ_1(bridge_end_obj, bridge_end);

static mp_obj_t bridge_stop(mp_obj_t self_in) {
    bridge_finish(MP_OBJ_TO_PTR(self_in), true);
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_1(bridge_stop_obj, bridge_stop);

static mp_obj_t bridge_del(mp_obj_t self_in) {
    bridge_finish(MP_OBJ_TO_PTR(self_in), false);
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_1(bridge_del_obj, bridge_del);

static mp_obj_t bridge_counts(mp_obj_t self_in) {
    stbus_bridge_obj_t *self = MP_OBJ_TO_PTR(self_in);
    mp_obj_t t[2] = {mp_obj_new_int_from_uint(self->b.to_bus), mp_obj_new_int_from_uint(self->b.to_host)};
    return mp_obj_new_tuple(2, t);
}
static MP_DEFINE_CONST_FUN_OBJ_1(bridge_counts_obj, bridge_counts);

static const mp_rom_map_elem_t bridge_locals_table[] = {
    { MP_ROM_QSTR(MP_QSTR_end), MP_ROM_PTR(&bridge_end_obj) },
    { MP_ROM_QSTR(MP_QSTR_stop), MP_ROM_PTR(&bridge_stop_obj) },
    { MP_ROM_QSTR(MP_QSTR_counts), MP_ROM_PTR(&bridge_counts_obj) },
    { MP_ROM_QSTR(MP_QSTR___del__), MP_ROM_PTR(&bridge_del_obj) },
};
static MP_DEFINE_CONST_DICT(bridge_locals, bridge_locals_table);

MP_DEFINE_CONST_OBJ_TYPE(
    stbus_type_bridge, MP_QSTR_Bridge, MP_TYPE_FLAG_NONE,
    make_new, bridge_make_new,
    locals_dict, &bridge_locals
    );
