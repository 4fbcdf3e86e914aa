// ESP-IDF (v5.x) back end: UART driver for the servo bus, LEDC for motor PWM.
//
// Resources, chosen to stay clear of MicroPython's own drivers:
// - UART: the number given to Bus (default 2). UART 0 (REPL) is refused, and so is a
//   UART whose driver someone else (machine.UART) installed.
// - LEDC: low-speed group, timer 3, channels from the top down (7, 6, ... on ESP32 and
//   S3; 5, 4, ... on C3). machine.PWM does not know about them but hands out channels
//   and timers from the bottom up (high-speed group first on the ESP32), so keep
//   machine.PWM below that: on the ESP32 at most 8 + (8 - motors) channels and 7
//   distinct frequencies; on single-group chips LEDC_CHANNEL_MAX - motors channels
//   and 3 frequencies.
#if defined(ESP_PLATFORM)

#include "stbus_port.h"
#include "stbus_bridge.h"

#include <errno.h>
#include <stdbool.h>
#include <string.h>

#include "driver/gpio.h"
#include "driver/ledc.h"
#include "driver/uart.h"
#include "esp_idf_version.h"
#include "esp_timer.h"
#include "freertos/FreeRTOS.h"
#include "freertos/task.h"
#include "hal/uart_hal.h"
#include "lwip/sockets.h"
#include "soc/soc_caps.h"
#include "soc/uart_pins.h"

#define RX_RING_SIZE (512)  // must exceed the 128-byte hardware FIFO

static uint8_t s_uart_owned[UART_NUM_MAX];

uint64_t stbus_ticks_us(void) {
    return (uint64_t)esp_timer_get_time();
}

int stbus_uart_open(stbus_uart_t *u, const char *path, int uart_num, uint32_t baud,
    int tx_pin, int rx_pin) {
    (void)path;
    u->handle = -1;
    u->baud = baud;
    if (uart_num <= 0 || uart_num >= UART_NUM_MAX || baud == 0) {
        return EINVAL;
    }
    if (s_uart_owned[uart_num] || uart_is_driver_installed(uart_num)) {
        return EBUSY;  // another Bus, or machine.UART, has it
    }
    uart_config_t cfg = {
        .baud_rate = (int)baud,
        .data_bits = UART_DATA_8_BITS,
        .parity = UART_PARITY_DISABLE,
        .stop_bits = UART_STOP_BITS_1,
        .flow_ctrl = UART_HW_FLOWCTRL_DISABLE,
        .source_clk = UART_SCLK_DEFAULT,
    };
    // No TX ring: uart_write_bytes then blocks until the bytes are in the FIFO,
    // which is what a request/reply bus wants.
    if (uart_driver_install(uart_num, RX_RING_SIZE, 0, 0, NULL, 0) != ESP_OK) {
        return EIO;
    }
    if (uart_param_config(uart_num, &cfg) != ESP_OK
        || uart_set_pin(uart_num, tx_pin, rx_pin, UART_PIN_NO_CHANGE, UART_PIN_NO_CHANGE) != ESP_OK
        // Hand bytes to the ring buffer 2 symbol times after the line goes idle
        // (default 10), so a reply is readable about 20 us after its last byte.
        || uart_set_rx_timeout(uart_num, 2) != ESP_OK) {
        uart_driver_delete(uart_num);
        return EINVAL;
    }
    s_uart_owned[uart_num] = 1;
    u->handle = uart_num;
    return 0;
}

void stbus_uart_close(stbus_uart_t *u) {
    if (u->handle > 0 && u->handle < UART_NUM_MAX && s_uart_owned[u->handle]) {
        uart_driver_delete(u->handle);
        s_uart_owned[u->handle] = 0;
    }
    u->handle = -1;
}

int stbus_uart_flush_input(stbus_uart_t *u) {
    return uart_flush_input(u->handle) == ESP_OK ? 0 : EIO;
}

int stbus_uart_write(stbus_uart_t *u, const uint8_t *buf, size_t n) {
    if (uart_write_bytes(u->handle, buf, n) != (int)n) {
        return EIO;
    }
    // Time on the wire at 10 bits per byte, plus two ticks of slack.
    uint64_t us = (uint64_t)n * 10u * 1000000u / u->baud;
    TickType_t ticks = (TickType_t)(us / (1000u * portTICK_PERIOD_MS)) + 2;
    esp_err_t e = uart_wait_tx_done(u->handle, ticks);
    return e == ESP_OK ? 0 : (e == ESP_ERR_TIMEOUT ? ETIMEDOUT : EIO);
}

int stbus_uart_read(stbus_uart_t *u, uint8_t *buf, size_t n, uint32_t timeout_us, size_t *got) {
    // A FreeRTOS tick (10 ms by default) is far longer than a servo reply, so block in
    // whole ticks only while the deadline is at least two ticks away, and poll after.
    const int64_t tick_us = 1000 * (int64_t)portTICK_PERIOD_MS;
    int64_t t0 = esp_timer_get_time();
    *got = 0;
    for (;;) {
        int64_t left = (int64_t)timeout_us - (esp_timer_get_time() - t0);
        TickType_t wait = left >= 2 * tick_us ? (TickType_t)(left / tick_us - 1) : 0;
        int r = uart_read_bytes(u->handle, buf + *got, (uint32_t)(n - *got), wait);
        if (r < 0) {
            return EIO;
        }
        *got += (size_t)r;
        if (*got >= n || left <= 0) {
            return 0;
        }
        if (wait == 0) {
            taskYIELD();  // let other tasks of our priority (other MicroPython threads) run
        }
    }
}

// ---- motor PWM ----

#define PWM_MODE LEDC_LOW_SPEED_MODE
#define PWM_TIMER LEDC_TIMER_3

static uint32_t s_ledc_used;  // bit per LEDC channel taken by a MotorPWM
static uint8_t s_timer_users;
static uint32_t s_timer_freq;
static uint8_t s_timer_bits;

// Use the clock machine.PWM picks: on all chips but the ESP32 and S2 every LEDC timer
// must share one clock source.
#if SOC_LEDC_SUPPORT_APB_CLOCK
#define PWM_CLK LEDC_USE_APB_CLK
#define PWM_SRC_HZ (80000000u)
#elif SOC_LEDC_SUPPORT_PLL_DIV_CLOCK
#define PWM_CLK LEDC_USE_PLL_DIV_CLK
#define PWM_SRC_HZ (60000000u)  // the slowest PLL divider among the chips that have one
#else
#define PWM_CLK LEDC_USE_XTAL_CLK
#define PWM_SRC_HZ (40000000u)
#endif

static uint8_t duty_bits_for(uint32_t freq) {
    uint8_t bits = 1;
    while (bits < 16 && bits + 1 < SOC_LEDC_TIMER_BIT_WIDTH
           && ((uint64_t)freq << (bits + 1)) <= PWM_SRC_HZ) {
        bits++;
    }
    return bits;
}

// Range check first: in some IDF versions the macro shifts by the pin number unchecked.
static bool valid_out(int pin) {
    return pin >= 0 && pin < GPIO_NUM_MAX && GPIO_IS_VALID_OUTPUT_GPIO(pin);
}

static int out_pin(int pin, int level) {
    if (pin < 0) {
        return 0;
    }
    if (!valid_out(pin)) {
        return EINVAL;
    }
    if (gpio_set_direction(pin, GPIO_MODE_OUTPUT) != ESP_OK || gpio_set_level(pin, level) != ESP_OK) {
        return EIO;
    }
    return 0;
}

static int timer_acquire(uint32_t freq) {
    if (s_timer_users > 0) {
        return freq == s_timer_freq ? 0 : EBUSY;  // one timer: one frequency
    }
    uint8_t bits = duty_bits_for(freq);
    ledc_timer_config_t t = {
        .speed_mode = PWM_MODE,
        .duty_resolution = (ledc_timer_bit_t)bits,
        .timer_num = PWM_TIMER,
        .freq_hz = freq,
        .clk_cfg = PWM_CLK,
    };
    if (ledc_timer_config(&t) != ESP_OK) {
        return EINVAL;
    }
    s_timer_freq = freq;
    s_timer_bits = bits;
    return 0;
}

static void timer_release(void) {
    if (s_timer_users == 0 || --s_timer_users > 0) {
        return;
    }
    ledc_timer_pause(PWM_MODE, PWM_TIMER);
    #if ESP_IDF_VERSION >= ESP_IDF_VERSION_VAL(5, 1, 0)
    ledc_timer_config_t t = {.speed_mode = PWM_MODE, .timer_num = PWM_TIMER, .deconfigure = true};
    ledc_timer_config(&t);
    #endif
}

static void release_channels(stbus_pwm_t *m) {
    for (int i = 0; i < STBUS_PWM_MAX_CH; i++) {
        if (m->ledc_ch[i] >= 0) {
            ledc_stop(PWM_MODE, (ledc_channel_t)m->ledc_ch[i], 0);
            s_ledc_used &= ~(1u << m->ledc_ch[i]);
            m->ledc_ch[i] = -1;
        }
    }
}

int stbus_pwm_init(stbus_pwm_t *m) {
    m->active = 0;
    for (int i = 0; i < STBUS_PWM_MAX_CH; i++) {
        m->ledc_ch[i] = -1;
    }
    if (m->n == 0 || m->n > STBUS_PWM_MAX_CH || m->freq == 0) {
        return EINVAL;
    }
    int err = timer_acquire(m->freq);
    if (err != 0) {
        return err;
    }
    s_timer_users++;
    m->duty_bits = s_timer_bits;
    err = out_pin(m->stby, 0);  // start in standby
    for (int i = 0; i < m->n && err == 0; i++) {
        const stbus_motor_pins_t *p = &m->pins[i];
        err = out_pin(p->in1, 0);
        if (err == 0) {
            err = out_pin(p->in2, 0);
        }
        if (err == 0 && !valid_out(p->pwm)) {
            err = EINVAL;
        }
        int ch = LEDC_CHANNEL_MAX - 1;
        while (err == 0 && ch >= 0 && (s_ledc_used & (1u << ch))) {
            ch--;
        }
        if (err == 0 && ch < 0) {
            err = EBUSY;
        }
        if (err == 0) {
            ledc_channel_config_t c = {
                .gpio_num = p->pwm,
                .speed_mode = PWM_MODE,
                .channel = (ledc_channel_t)ch,
                .intr_type = LEDC_INTR_DISABLE,
                .timer_sel = PWM_TIMER,
                .duty = 0,
                .hpoint = 0,
            };
            if (ledc_channel_config(&c) != ESP_OK) {
                err = EIO;
            } else {
                s_ledc_used |= 1u << ch;
                m->ledc_ch[i] = (int8_t)ch;
            }
        }
    }
    if (err != 0) {
        release_channels(m);
        timer_release();
        return err;
    }
    m->active = 1;
    return 0;
}

int stbus_pwm_apply(stbus_pwm_t *m, const stbus_motor_level_t *lv) {
    if (!m->active) {
        return EBADF;
    }
    // Drop the IN pins that go low before raising the others: passing through
    // coast (both low) rather than short brake (both high) when reversing.
    for (int pass = 0; pass < 2; pass++) {
        for (int i = 0; i < m->n; i++) {
            const stbus_motor_pins_t *p = &m->pins[i];
            if (p->in1 >= 0 && (lv[i].in1 != 0) == pass) {
                gpio_set_level(p->in1, pass);
            }
            if (p->in2 >= 0 && (lv[i].in2 != 0) == pass) {
                gpio_set_level(p->in2, pass);
            }
        }
    }
    uint32_t full = 1u << m->duty_bits;
    for (int i = 0; i < m->n; i++) {
        uint32_t d = lv[i].duty >= 0xFFFFu ? full : ((uint32_t)lv[i].duty << m->duty_bits) >> 16;
        ledc_channel_t ch = (ledc_channel_t)m->ledc_ch[i];
        if (ledc_set_duty(PWM_MODE, ch, d) != ESP_OK || ledc_update_duty(PWM_MODE, ch) != ESP_OK) {
            return EIO;
        }
    }
    return 0;
}

int stbus_pwm_standby(stbus_pwm_t *m, int on) {
    if (!m->active) {
        return EBADF;
    }
    return (m->stby >= 0 && gpio_set_level(m->stby, on ? 0 : 1) != ESP_OK) ? EIO : 0;
}

void stbus_pwm_deinit(stbus_pwm_t *m) {
    if (!m->active) {
        return;
    }
    // Leave every pin driven low (motor off, driver in standby) rather than reset:
    // a reset pin floats or is pulled up, which could start a motor.
    release_channels(m);
    for (int i = 0; i < m->n; i++) {
        out_pin(m->pins[i].in1, 0);
        out_pin(m->pins[i].in2, 0);
    }
    out_pin(m->stby, 0);
    timer_release();
    m->active = 0;
}

// ---- servo-bus bridge (stbus_bridge.h): endpoints, one FreeRTOS task per direction ----
// The tasks block in the UART driver or lwIP until bytes come, so nothing of the VM is
// in the loop; the console side (UART0, whose interrupt belongs to the REPL) is
// serviced by a 200 us esp_timer instead, see below.

#define BRIDGE_STACK (3072)
#define BRIDGE_PRIO (ESP_TASK_PRIO_MIN + 2)  // above the MicroPython task: bytes go first
#define BUS_RX_THRESHOLD (16)  // hand bus bytes over every 16, not 120 (long sync-read bursts)

static TickType_t ticks_for(uint32_t us) {
    TickType_t t = (TickType_t)(us / (1000u * portTICK_PERIOD_MS));
    return t > 0 ? t : 1;
}

// The servo bus: the driver Bus installed.
static int uart_read_some(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_us, size_t *got) {
    int num = ((stbus_uart_t *)ctx)->handle;
    *got = 0;
    int r = uart_read_bytes(num, buf, 1, ticks_for(timeout_us));  // wakes with the first byte
    if (r <= 0) {
        return r < 0 ? EIO : 0;
    }
    size_t more = 0;
    uart_get_buffered_data_len(num, &more);
    if (more > cap - 1) {
        more = cap - 1;
    }
    int k = more > 0 ? uart_read_bytes(num, buf + 1, (uint32_t)more, 0) : 0;
    *got = 1 + (size_t)(k > 0 ? k : 0);
    return 0;
}

static int uart_send(void *ctx, const uint8_t *buf, size_t n) {
    // No TX ring (see stbus_uart_open): returns once the bytes are in the FIFO.
    return uart_write_bytes(((stbus_uart_t *)ctx)->handle, buf, n) == (int)n ? 0 : EIO;
}

void stbus_end_uart(stbus_end_t *e, stbus_uart_t *u) {
    uart_set_rx_full_threshold(u->handle, BUS_RX_THRESHOLD);
    e->read_some = uart_read_some;
    e->send = uart_send;
    e->ctx = u;
}

// A TCP client: an lwIP socket (asyncio made it non-blocking).
static int sock_wait(int fd, bool wr, uint32_t timeout_us) {
    fd_set set;
    FD_ZERO(&set);
    FD_SET(fd, &set);
    struct timeval tv = {.tv_sec = timeout_us / 1000000u, .tv_usec = timeout_us % 1000000u};
    int r = lwip_select(fd + 1, wr ? NULL : &set, wr ? &set : NULL, NULL, &tv);
    return r < 0 ? -errno : r;
}

static int sock_read_some(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_us, size_t *got) {
    int fd = ((stbus_uart_t *)ctx)->handle;
    *got = 0;
    int r = sock_wait(fd, false, timeout_us);
    if (r <= 0) {
        return r < 0 ? -r : 0;
    }
    ssize_t k = lwip_recv(fd, buf, cap, MSG_DONTWAIT);
    if (k > 0) {
        *got = (size_t)k;
        return 0;
    }
    if (k == 0) {
        return EPIPE;  // the client closed
    }
    return (errno == EAGAIN || errno == EWOULDBLOCK) ? 0 : errno;
}

static int sock_send(void *ctx, const uint8_t *buf, size_t n) {
    int fd = ((stbus_uart_t *)ctx)->handle;
    size_t off = 0;
    int64_t t0 = esp_timer_get_time();
    while (off < n) {
        ssize_t k = lwip_send(fd, buf + off, n - off, MSG_DONTWAIT);
        if (k > 0) {
            off += (size_t)k;
            continue;
        }
        if (k < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
            return errno;
        }
        if (esp_timer_get_time() - t0 > 1000000) {
            return ETIMEDOUT;  // the client stopped reading
        }
        sock_wait(fd, true, 10000u);
    }
    return 0;
}

void stbus_end_socket(stbus_end_t *e, stbus_uart_t *u) {
    e->read_some = sock_read_some;
    e->send = sock_send;
    e->ctx = u;
}

// The console UART. MicroPython's REPL installed its own interrupt on UART0 and keeps
// no handle to free it, so the IDF driver cannot be installed there. Instead the
// REPL's receive interrupts are masked and a 200 us esp_timer moves bytes between the
// FIFOs (128 bytes each, 1.28 ms at 1 Mbaud) and two rings; it also watches for a
// break held 100 ms on RX. stbus_console_release unmasks the REPL again.
#define CON_RING (1024)  // power of two
#define CON_POLL_US (200)
#define CON_BREAK_US (100000)

static struct {
    esp_timer_handle_t timer;
    TaskHandle_t reader;
    uint32_t saved_baud;
    int64_t low_since;  // a break seen and the line still low since then, or 0
    uint32_t rx_head, rx_tail, tx_head, tx_tail;  // free-running; one writer each
    uint32_t overruns;
    uint8_t brk;
    uint8_t rx[CON_RING], tx[CON_RING];
} s_con;

#define CON_HAL(name) uart_hal_context_t name = {.dev = UART_LL_GET_HW(0)}
#define AL(x) __atomic_load_n(&(x), __ATOMIC_ACQUIRE)
#define AS(x, v) __atomic_store_n(&(x), (v), __ATOMIC_RELEASE)

static void con_poll(void *arg) {
    (void)arg;
    CON_HAL(hal);
    uint8_t tmp[SOC_UART_FIFO_LEN];
    int n = (int)uart_hal_get_rxfifo_len(&hal);
    if (n > 0) {
        if (n > (int)sizeof tmp) {
            n = sizeof tmp;
        }
        uart_hal_read_rxfifo(&hal, tmp, &n);
        uint32_t head = s_con.rx_head, tail = AL(s_con.rx_tail);
        for (int i = 0; i < n; i++) {
            if (head - tail >= CON_RING) {
                s_con.overruns++;  // the bus side is not keeping up: drop, as a full FIFO would
                break;
            }
            s_con.rx[head++ % CON_RING] = tmp[i];
        }
        AS(s_con.rx_head, head);
    }
    uint32_t tail = s_con.tx_tail, head = AL(s_con.tx_head);
    uint32_t room = uart_hal_get_txfifo_len(&hal);
    while (head != tail && room > 0) {
        uint32_t i = tail % CON_RING;
        uint32_t k = head - tail;
        if (k > CON_RING - i) {
            k = CON_RING - i;  // up to the end of the ring
        }
        if (k > room) {
            k = room;
        }
        uint32_t w = 0;
        uart_hal_write_txfifo(&hal, s_con.tx + i, k, &w);
        if (w == 0) {
            break;
        }
        tail += w;
        room -= w;
    }
    AS(s_con.tx_tail, tail);
    if (uart_hal_get_intraw_mask(&hal) & UART_INTR_BRK_DET) {
        uart_hal_clr_intsts_mask(&hal, UART_INTR_BRK_DET);
        if (s_con.low_since == 0) {
            s_con.low_since = esp_timer_get_time();
        }
    }
    if (s_con.low_since != 0) {
        if (gpio_get_level(U0RXD_GPIO_NUM) != 0) {
            s_con.low_since = 0;  // a glitch or a framing error, not a held break
        } else if (esp_timer_get_time() - s_con.low_since >= CON_BREAK_US) {
            AS(s_con.brk, 1);
        }
    }
    TaskHandle_t r = s_con.reader;
    if (r != NULL && (AL(s_con.rx_head) != AL(s_con.rx_tail) || AL(s_con.brk))) {
        xTaskNotifyGive(r);
    }
}

static int con_read_some(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_us, size_t *got) {
    (void)ctx;
    *got = 0;
    s_con.reader = xTaskGetCurrentTaskHandle();
    for (int pass = 0; pass < 2; pass++) {
        if (AL(s_con.brk)) {
            return STBUS_ERR_BREAK;
        }
        uint32_t tail = s_con.rx_tail, head = AL(s_con.rx_head);
        while (tail != head && *got < cap) {
            buf[(*got)++] = s_con.rx[tail++ % CON_RING];
        }
        AS(s_con.rx_tail, tail);
        if (*got > 0 || pass > 0) {
            return 0;
        }
        ulTaskNotifyTake(pdTRUE, ticks_for(timeout_us));
    }
    return 0;
}

static int con_send(void *ctx, const uint8_t *buf, size_t n) {
    (void)ctx;
    int64_t t0 = esp_timer_get_time();
    size_t off = 0;
    while (off < n) {
        uint32_t head = s_con.tx_head, tail = AL(s_con.tx_tail);
        while (off < n && head - tail < CON_RING) {
            s_con.tx[head++ % CON_RING] = buf[off++];
        }
        AS(s_con.tx_head, head);
        if (off < n) {
            if (esp_timer_get_time() - t0 > 1000000) {
                return ETIMEDOUT;
            }
            vTaskDelay(1);  // the timer drains 128 bytes per FIFO time
        }
    }
    return 0;
}

int stbus_console_take(stbus_end_t *e, stbus_uart_t *u, int uart_num, uint32_t baud) {
    u->handle = -1;
    if (uart_num != 0 || baud == 0) {
        return EINVAL;
    }
    if (s_con.timer != NULL) {
        return EBUSY;
    }
    memset(&s_con, 0, sizeof s_con);
    const esp_timer_create_args_t args = {.callback = con_poll, .name = "stbus_con"};
    if (esp_timer_create(&args, &s_con.timer) != ESP_OK) {
        s_con.timer = NULL;
        return ENOMEM;
    }
    CON_HAL(hal);
    uart_hal_disable_intr_mask(&hal, UART_INTR_RXFIFO_FULL | UART_INTR_RXFIFO_TOUT);  // the REPL's
    uart_hal_clr_intsts_mask(&hal, UART_INTR_RXFIFO_FULL | UART_INTR_RXFIFO_TOUT | UART_INTR_BRK_DET);
    uart_get_baudrate(0, &s_con.saved_baud);
    uart_wait_tx_idle_polling(0);  // the confirmation line leaves at the old rate
    if (uart_set_baudrate(0, baud) != ESP_OK || esp_timer_start_periodic(s_con.timer, CON_POLL_US) != ESP_OK) {
        stbus_console_release(u);
        return EINVAL;
    }
    u->handle = 0;
    u->baud = baud;
    e->read_some = con_read_some;
    e->send = con_send;
    e->ctx = u;
    return 0;
}

void stbus_console_release(stbus_uart_t *u) {
    if (s_con.timer == NULL) {
        return;
    }
    esp_timer_stop(s_con.timer);
    esp_timer_delete(s_con.timer);
    s_con.timer = NULL;
    s_con.reader = NULL;
    uart_wait_tx_idle_polling(0);
    if (s_con.saved_baud) {
        uart_set_baudrate(0, s_con.saved_baud);
    }
    CON_HAL(hal);
    uart_hal_rxfifo_rst(&hal);  // servo bytes must not reach the REPL
    uart_hal_clr_intsts_mask(&hal, UART_INTR_RXFIFO_FULL | UART_INTR_RXFIFO_TOUT | UART_INTR_BRK_DET);
    uart_hal_ena_intr_mask(&hal, UART_INTR_RXFIFO_FULL | UART_INTR_RXFIFO_TOUT);
    u->handle = -1;
}

static void pump_task(stbus_bridge_t *b, int to_bus) {
    stbus_bridge_pump(b, to_bus);
    __atomic_sub_fetch(&b->running, 1, __ATOMIC_SEQ_CST);
    vTaskDelete(NULL);
}

static void pump_to_bus(void *arg) {
    pump_task(arg, 1);
}

static void pump_to_host(void *arg) {
    pump_task(arg, 0);
}

int stbus_bridge_start(stbus_bridge_t *b) {
    __atomic_store_n(&b->running, 2, __ATOMIC_SEQ_CST);
    if (xTaskCreate(pump_to_bus, "stbus_up", BRIDGE_STACK, b, BRIDGE_PRIO, NULL) != pdPASS) {
        __atomic_store_n(&b->running, 0, __ATOMIC_SEQ_CST);
        return ENOMEM;
    }
    if (xTaskCreate(pump_to_host, "stbus_down", BRIDGE_STACK, b, BRIDGE_PRIO, NULL) != pdPASS) {
        __atomic_sub_fetch(&b->running, 1, __ATOMIC_SEQ_CST);
        stbus_bridge_join(b);
        return ENOMEM;
    }
    return 0;
}

void stbus_bridge_join(stbus_bridge_t *b) {
    stbus_bridge_stop(b);
    while (__atomic_load_n(&b->running, __ATOMIC_SEQ_CST) > 0) {
        vTaskDelay(1);
    }
}

#else
typedef int stbus_esp32_unused_t;  // keep the translation unit non-empty
#endif
