/*
 * The fuzz HAL: hal.h with free virtual time, for firmware/fuzz/fuzz_commands.c; what it
 * models and what it leaves out is in fuzz_hal.h and docs/firmware.md (Fuzzing). Timer order
 * at equal times follows the sim HAL (sim_hal.c): tick (watchdog checked first), servo frame,
 * sample, main loop. The main loop runs once per millisecond, after that millisecond's
 * interrupts, and whenever host bytes arrive.
 */
#include "fuzz_hal.h"

#include <string.h>

#include "hal/hal.h"
#include "hal/sim/sim_internal.h"
#include "pdfs/app.h"
#include "pdfs/policy_store.h"

#define NS_PER_MS 1000000ull
#define TICK_NS NS_PER_MS
#define SAMPLE_NS (10ull * NS_PER_MS)
#define LOOP_NS NS_PER_MS
/* TX credit in 1e-9 byte: one byte is 1e9, a nanosecond of line time HAL_UART_BAUD / 10 */
#define BYTE_CREDIT 1000000000ull

typedef struct {
    uint8_t buf[HAL_UART_RX_RING > HAL_UART_TX_RING ? HAL_UART_RX_RING : HAL_UART_TX_RING];
    uint32_t cap, head, count;
} ring_t;

/* everything this HAL holds; saved and restored whole by the snapshot */
static struct {
    uint64_t now_ns, boot_ns;
    uint64_t next_tick_ns, next_sample_ns, next_servo_ns, next_loop_ns;
    uint64_t servo_period_ns;
    uint64_t stall_until_ns;
    uint16_t pwm_pending[HAL_SERVO_CHANNELS], pwm_out[HAL_SERVO_CHANNELS];
    bool wdt_running;
    uint64_t wdt_timeout_ns, wdt_last_kick_ns;
    hal_reset_reason_t reset_reason;
    int pending_reset; /* -1 none */
    ring_t rx, tx;
    uint64_t tx_credit;
    uint32_t rx_lost, rx_lost_total;
    int fail_program, fail_erase;
    bool flash_dirty; /* the sector is not erased any more */
} F;

static uint32_t g_flash_words[HAL_FLASH_POLICY_SIZE / 4u];
#define FLASH ((uint8_t *)g_flash_words)

/* ---- rings ----------------------------------------------------------------------------- */

/* n bytes in (the caller checked the room) / out (the caller checked the count) */
static void ring_write(ring_t *r, const uint8_t *src, uint32_t n)
{
    uint32_t at = r->head + r->count;
    if (at >= r->cap) {
        at -= r->cap;
    }
    const uint32_t first = n < r->cap - at ? n : r->cap - at;
    memcpy(r->buf + at, src, first);
    memcpy(r->buf, src + first, n - first);
    r->count += n;
}

static void ring_read(ring_t *r, uint8_t *dst, uint32_t n)
{
    const uint32_t first = n < r->cap - r->head ? n : r->cap - r->head;
    memcpy(dst, r->buf + r->head, first);
    memcpy(dst + first, r->buf, n - first);
    r->head += n;
    if (r->head >= r->cap) {
        r->head -= r->cap;
    }
    r->count -= n;
}

static void ring_clear(ring_t *r, uint32_t cap)
{
    r->cap = cap;
    r->head = 0;
    r->count = 0;
}

/* the TX pin: bytes leave while there is line time for them; an idle line banks nothing */
static void tx_drain(void)
{
    const uint64_t may = F.tx_credit / BYTE_CREDIT;
    const uint32_t n = may < F.tx.count ? (uint32_t)may : F.tx.count;
    if (n > 0u) {
        uint8_t out[HAL_UART_TX_RING];
        ring_read(&F.tx, out, n);
        F.tx_credit -= (uint64_t)n * BYTE_CREDIT;
        fz_tx_sink(out, n);
    }
    if (F.tx.count == 0u) {
        F.tx_credit = 0;
    }
}

static void tx_line_time(uint64_t ns)
{
    if (F.tx.count > 0u) {
        F.tx_credit += ns * (HAL_UART_BAUD / 10u);
        tx_drain();
    }
}

/* ---- sim_clock.h: what the I2C bus model spends ------------------------------------------ */

/* sim_i2c.c spends a transfer's bus time on the simulation's clock (sim_clock_consume_ns, inline
 * over g_sim_clock). Here that clock is a sink nobody reads: virtual time is F.now_ns, moved only
 * by the harness, so bus time is free. */
sim_clock_t g_sim_clock;

/* ---- hal.h ------------------------------------------------------------------------------- */

uint32_t hal_time_us(void)
{
    return (uint32_t)((F.now_ns - F.boot_ns) / 1000u);
}

uint32_t hal_time_ms(void)
{
    return (uint32_t)((F.now_ns - F.boot_ns) / NS_PER_MS);
}

uint32_t hal_irq_save(void)
{
    return 0; /* interrupts run between main-loop iterations only */
}

void hal_irq_restore(uint32_t state)
{
    (void)state;
}

void hal_led_set(bool on)
{
    (void)on;
}

const char *hal_board_name(void)
{
    return "fuzz";
}

const char *hal_mcu_name(void)
{
    return "host";
}

void hal_clock_info(hal_clock_info_t *out)
{
    *out = (hal_clock_info_t){.sysclk_hz = 100000000u, .hclk_hz = 100000000u, .pclk1_hz = 50000000u,
                              .pclk2_hz = 100000000u, .source = HAL_CLOCK_HOST};
}

bool hal_fault_last(hal_fault_record_t *out)
{
    (void)out;
    return false; /* no CPU fault model here (the QEMU tests cover the fault handlers) */
}

int hal_pwm_set_rate(uint32_t hz)
{
    if (hz < HAL_SERVO_RATE_MIN_HZ || hz > HAL_SERVO_RATE_MAX_HZ) {
        return PDFS_E_ARG;
    }
    F.servo_period_ns = 1000000000ull / hz;
    return 0;
}

void hal_pwm_set_us(unsigned channel, uint16_t pulse_us)
{
    if (channel < HAL_SERVO_CHANNELS) {
        const uint64_t period_us = F.servo_period_ns / 1000u;
        F.pwm_pending[channel] = pulse_us > period_us ? (uint16_t)period_us : pulse_us;
    }
}

hal_reset_reason_t hal_reset_reason(void)
{
    return F.reset_reason;
}

void hal_watchdog_start(uint32_t timeout_ms)
{
    F.wdt_running = true;
    F.wdt_timeout_ns = (uint64_t)timeout_ms * NS_PER_MS;
    F.wdt_last_kick_ns = F.now_ns;
}

void hal_watchdog_kick(void)
{
    F.wdt_last_kick_ns = F.now_ns;
}

void hal_system_reset(void)
{
    F.pending_reset = HAL_RESET_SOFTWARE;
}

void hal_init(uint32_t servo_rate_hz)
{
    F.boot_ns = F.now_ns;
    if (hal_pwm_set_rate(servo_rate_hz) != 0) {
        F.servo_period_ns = 1000000000ull / 50u;
    }
    memset(F.pwm_pending, 0, sizeof F.pwm_pending);
    memset(F.pwm_out, 0, sizeof F.pwm_out);
    F.wdt_running = false;
    F.next_tick_ns = F.now_ns + TICK_NS;
    F.next_sample_ns = F.now_ns + SAMPLE_NS;
    F.next_servo_ns = F.now_ns + F.servo_period_ns;
    F.next_loop_ns = F.now_ns;
}

size_t hal_uart_read(uint8_t *buf, size_t max)
{
    const uint32_t n = max < F.rx.count ? (uint32_t)max : F.rx.count;
    if (n > 0u) {
        ring_read(&F.rx, buf, n);
        fz_rx_read_hook(buf, n);
    }
    return n;
}

int hal_uart_write(const uint8_t *buf, size_t n)
{
    if (n > F.tx.cap - F.tx.count) {
        return PDFS_E_NOSPACE;
    }
    ring_write(&F.tx, buf, (uint32_t)n);
    return 0;
}

size_t hal_uart_tx_free(void)
{
    return F.tx.cap - F.tx.count;
}

size_t hal_uart_tx_pending(void)
{
    return F.tx.count;
}

uint32_t hal_uart_rx_lost(void)
{
    return F.rx_lost;
}

const uint8_t *hal_flash_policy_base(void)
{
    return FLASH;
}

int hal_flash_policy_erase(void)
{
    if (F.fail_erase > 0) {
        F.fail_erase--;
        return PDFS_E_FLASH;
    }
    memset(FLASH, 0xFF, HAL_FLASH_POLICY_SIZE);
    return 0;
}

int hal_flash_policy_write(uint32_t offset, const void *data, size_t n)
{
    if ((offset % 4u) != 0u || (n % 4u) != 0u || offset > HAL_FLASH_POLICY_SIZE ||
        n > HAL_FLASH_POLICY_SIZE - offset) {
        return PDFS_E_ARG;
    }
    const uint8_t *src = (const uint8_t *)data;
    F.flash_dirty = true;
    for (size_t i = 0; i < n; i++) {
        FLASH[offset + i] &= src[i]; /* programming only clears bits */
    }
    if (F.fail_program > 0) {
        F.fail_program--;
        FLASH[offset] = 0x00u; /* a word that did not program as asked */
        return PDFS_E_FLASH;
    }
    return memcmp(FLASH + offset, src, n) == 0 ? 0 : PDFS_E_FLASH;
}

/* ---- board ------------------------------------------------------------------------------- */

static void board_boot(hal_reset_reason_t why)
{
    F.reset_reason = why;
    F.pending_reset = -1;
    F.stall_until_ns = 0;
    ring_clear(&F.rx, HAL_UART_RX_RING);
    ring_clear(&F.tx, HAL_UART_TX_RING);
    F.tx_credit = 0;
    F.rx_lost = 0;
    if (why == HAL_RESET_POWER_ON || why == HAL_RESET_BROWN_OUT) {
        g_sim_mpu.bus.reset(&g_sim_mpu.bus);
        g_sim_ina.bus.reset(&g_sim_ina.bus);
    }
    fz_boot_hook((int)why);
    pdfs_app_init();
}

void fz_power_on(void)
{
    memset(&F, 0, sizeof F);
    F.pending_reset = -1;
    memset(FLASH, 0xFF, HAL_FLASH_POLICY_SIZE);
    emul_mpu6050_setup(&g_sim_mpu, 0x68);
    emul_ina219_setup(&g_sim_ina, 0x40);
    /* the firmware's RAM as the C start-up code leaves it: zero */
    memset(&g_pdfs_app, 0, sizeof g_pdfs_app);
    memset((void *)(uintptr_t)pdfs_policy_store_buffer(), 0, PDFS_POLICY_MAX_BYTES);
    board_boot(HAL_RESET_POWER_ON);
}

void fz_reset(int reason)
{
    if (reason < 0 || reason >= (int)HAL_RESET_REASON_COUNT || reason == HAL_RESET_FAULT) {
        reason = HAL_RESET_PIN;
    }
    board_boot((hal_reset_reason_t)reason);
}

void fz_poll(void)
{
    if (F.now_ns < F.stall_until_ns) {
        return; /* the main loop is stuck: nothing reads the RX ring */
    }
    pdfs_app_poll();
    if (F.pending_reset >= 0) {
        board_boot((hal_reset_reason_t)F.pending_reset);
    }
}

void fz_rx(const uint8_t *b, size_t n, bool burst)
{
    size_t i = 0;
    while (i < n) {
        if (F.rx.count == F.rx.cap && !burst) {
            fz_poll(); /* a stalled loop reads nothing: the bytes below are lost */
        }
        const uint32_t room = F.rx.cap - F.rx.count;
        const uint32_t k = n - i < room ? (uint32_t)(n - i) : room;
        const size_t taken = k > 0u ? k : n - i;
        if (k > 0u) {
            ring_write(&F.rx, b + i, k);
        } else {
            F.rx_lost += (uint32_t)taken; /* the RX interrupt found the ring full */
            F.rx_lost_total += (uint32_t)taken;
        }
        i += taken;
        if (F.tx.count > 0u) { /* full duplex: as many byte times passed on the TX line */
            F.tx_credit += (uint64_t)taken * BYTE_CREDIT;
            tx_drain();
        }
    }
    fz_poll();
}

static uint64_t min_u64(uint64_t a, uint64_t b)
{
    return a < b ? a : b;
}

void fz_advance_ms(uint32_t ms)
{
    const uint64_t end = F.now_ns + (uint64_t)ms * NS_PER_MS;
    for (;;) {
        const uint64_t loop_at = F.next_loop_ns < F.stall_until_ns ? F.stall_until_ns
                                                                    : F.next_loop_ns;
        const uint64_t t = min_u64(min_u64(F.next_tick_ns, F.next_sample_ns),
                                   min_u64(F.next_servo_ns, loop_at));
        if (t > end) {
            break;
        }
        if (t > F.now_ns) {
            tx_line_time(t - F.now_ns);
            F.now_ns = t;
        }
        if (F.next_tick_ns <= F.now_ns) {
            F.next_tick_ns += TICK_NS;
            if (F.wdt_running && F.now_ns - F.wdt_last_kick_ns > F.wdt_timeout_ns) {
                board_boot(HAL_RESET_WATCHDOG);
                continue;
            }
            pdfs_app_isr_tick_1khz();
        } else if (F.next_servo_ns <= F.now_ns) {
            F.next_servo_ns += F.servo_period_ns;
            memcpy(F.pwm_out, F.pwm_pending, sizeof F.pwm_out);
            pdfs_app_isr_servo_frame();
        } else if (F.next_sample_ns <= F.now_ns) {
            F.next_sample_ns += SAMPLE_NS;
            pdfs_app_isr_sample_100hz();
        } else {
            F.next_loop_ns = F.now_ns + LOOP_NS;
            fz_poll();
        }
    }
    if (F.now_ns < end) {
        tx_line_time(end - F.now_ns);
        F.now_ns = end;
    }
}

void fz_stall_ms(uint32_t ms)
{
    F.stall_until_ns = F.now_ns + (uint64_t)ms * NS_PER_MS;
}

void fz_tx_flush(void)
{
    F.tx_credit = (uint64_t)F.tx.count * BYTE_CREDIT;
    tx_drain();
}

void fz_sensor_fault(int device, int fault)
{
    if (fault < PDFS_SIM_FAULT_NONE || fault > PDFS_SIM_FAULT_HANG) {
        return;
    }
    if (device == PDFS_SIM_DEV_IMU) {
        g_sim_mpu.bus.fault = fault;
    } else if (device == PDFS_SIM_DEV_POWER) {
        g_sim_ina.bus.fault = fault;
    }
}

void fz_flash_fail_next(int program_ops, int erase_ops)
{
    F.fail_program = program_ops;
    F.fail_erase = erase_ops;
}

uint32_t fz_time_ms(void)
{
    return hal_time_ms();
}

uint32_t fz_rx_lost_total(void)
{
    return F.rx_lost_total;
}

/* ---- snapshot ---------------------------------------------------------------------------- */

static struct {
    __typeof__(F) hal;
    pdfs_app_t app;
    uint8_t upload[PDFS_POLICY_MAX_BYTES];
    emul_mpu6050_t mpu;
    emul_ina219_t ina;
} g_snap;

void fz_snapshot_save(void)
{
    /* memcpy, not assignment: the equality check compares padding bytes too */
    memcpy(&g_snap.hal, &F, sizeof F);
    memcpy(&g_snap.app, &g_pdfs_app, sizeof g_snap.app);
    memcpy(g_snap.upload, pdfs_policy_store_buffer(), sizeof g_snap.upload);
    memcpy(&g_snap.mpu, &g_sim_mpu, sizeof g_sim_mpu);
    memcpy(&g_snap.ina, &g_sim_ina, sizeof g_sim_ina);
}

void fz_snapshot_restore(void)
{
    if (F.flash_dirty) {
        memset(FLASH, 0xFF, HAL_FLASH_POLICY_SIZE); /* the snapshot's sector is erased */
    }
    memcpy(&F, &g_snap.hal, sizeof F);
    memcpy(&g_pdfs_app, &g_snap.app, sizeof g_pdfs_app);
    memcpy((void *)(uintptr_t)pdfs_policy_store_buffer(), g_snap.upload, sizeof g_snap.upload);
    memcpy(&g_sim_mpu, &g_snap.mpu, sizeof g_sim_mpu);
    memcpy(&g_sim_ina, &g_snap.ina, sizeof g_sim_ina);
}

bool fz_snapshot_equal(void)
{
    static const uint32_t erased = 0xFFFFFFFFu;
    bool flash_erased = true;
    for (size_t i = 0; i < HAL_FLASH_POLICY_SIZE / 4u && flash_erased; i++) {
        flash_erased = memcmp(&g_flash_words[i], &erased, 4) == 0;
    }
    return flash_erased && memcmp(&g_snap.hal, &F, sizeof F) == 0 &&
           memcmp(&g_snap.app, &g_pdfs_app, sizeof g_pdfs_app) == 0 &&
           memcmp(g_snap.upload, pdfs_policy_store_buffer(), sizeof g_snap.upload) == 0 &&
           memcmp(&g_snap.mpu, &g_sim_mpu, sizeof g_sim_mpu) == 0 &&
           memcmp(&g_snap.ina, &g_sim_ina, sizeof g_sim_ina) == 0;
}
