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

#include <errno.h>
#include <stdbool.h>

#include "driver/gpio.h"
#include "driver/ledc.h"
#include "driver/uart.h"
#include "esp_idf_version.h"
#include "esp_timer.h"
#include "freertos/FreeRTOS.h"
#include "freertos/task.h"
#include "soc/soc_caps.h"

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

#else
typedef int stbus_esp32_unused_t;  // keep the translation unit non-empty
#endif
