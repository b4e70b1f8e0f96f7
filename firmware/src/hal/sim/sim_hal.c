/*
 * Simulation HAL: the board in virtual time (docs/contracts.md 10, pdfs/sim_api.h).
 *
 * One timeline in nanoseconds. pdfs_sim_advance_us() runs, in time order: the 1 kHz tick,
 * the 100 Hz sampling timer, the servo frame timer (all three fixed-rate, drift-free), UART
 * byte completions (sim_uart.c) and main-loop iterations (every loop period, default
 * 100 us, unless stalled). HAL calls that take bus time (I2C) advance the CPU's clock, so
 * events due meanwhile run late, as on a busy CPU. The watchdog is checked on every tick.
 * The clock itself is sim_clock.c's; this unit is the scheduler on it (sim_internal.h: who
 * depends on whom).
 */
#include <string.h>

#include "pdfs/app.h"
#include "hal/hal.h"
#include "sim_internal.h"

#define NS_PER_US 1000ull
#define TICK_NS 1000000ull
#define SAMPLE_NS 10000000ull
#define NEVER UINT64_MAX

static struct {
    bool initialised;
    uint64_t next_tick_ns, next_sample_ns, next_servo_ns, next_loop_ns;
    uint64_t servo_period_ns;
    uint64_t loop_period_ns;
    uint64_t stall_until_ns;
    /* servo */
    uint16_t pwm_pending[HAL_SERVO_CHANNELS];
    uint16_t pwm_out[HAL_SERVO_CHANNELS];
    /* watchdog */
    bool wdt_running;
    uint64_t wdt_timeout_ns;
    uint64_t wdt_last_kick_ns;
    /* reset */
    hal_reset_reason_t reset_reason;
    int pending_reset; /* -1 none */
    uint32_t reset_counts[HAL_RESET_REASON_COUNT];
    /* faults (pdfs_sim_fault): the record survives the reset it causes, as .noinit does */
    hal_fault_record_t fault;
    bool fault_pending, have_fault;
    uint32_t seed;
    uint32_t servo_frames;
    bool in_app;
} S = {.pending_reset = -1, .loop_period_ns = 100000ull};

/* ---- interrupts and LED -------------------------------------------------------------- */

uint32_t hal_irq_save(void)
{
    return 0; /* the simulation runs interrupts between main-loop iterations only */
}

void hal_irq_restore(uint32_t state)
{
    (void)state;
}

void hal_led_set(bool on)
{
    (void)on;
}

/* ---- PWM ----------------------------------------------------------------------------- */

int hal_pwm_set_rate(uint32_t hz)
{
    if (hz < HAL_SERVO_RATE_MIN_HZ || hz > HAL_SERVO_RATE_MAX_HZ) {
        return PDFS_E_ARG;
    }
    S.servo_period_ns = 1000000000ull / hz;
    return 0;
}

void hal_pwm_set_us(unsigned channel, uint16_t pulse_us)
{
    if (channel < HAL_SERVO_CHANNELS) {
        const uint64_t period_us = S.servo_period_ns / NS_PER_US;
        S.pwm_pending[channel] = pulse_us > period_us ? (uint16_t)period_us : pulse_us;
    }
}

/* ---- watchdog and reset -------------------------------------------------------------- */

hal_reset_reason_t hal_reset_reason(void)
{
    return S.reset_reason;
}

void hal_watchdog_start(uint32_t timeout_ms)
{
    S.wdt_running = true;
    S.wdt_timeout_ns = (uint64_t)timeout_ms * 1000000ull;
    S.wdt_last_kick_ns = sim_clock_now_ns();
}

void hal_watchdog_kick(void)
{
    S.wdt_last_kick_ns = sim_clock_now_ns();
}

void hal_system_reset(void)
{
    S.pending_reset = HAL_RESET_SOFTWARE;
}

/* ---- clocks and faults --------------------------------------------------------------- */

static void board_boot(hal_reset_reason_t why);

const char *hal_board_name(void)
{
    return "emulator";
}

const char *hal_mcu_name(void)
{
    return "host";
}

void hal_clock_info(hal_clock_info_t *out)
{
    /* the simulation runs no clock tree; it models the board's intended one */
    *out = (hal_clock_info_t){.sysclk_hz = 100000000u, .hclk_hz = 100000000u, .pclk1_hz = 50000000u,
                              .pclk2_hz = 100000000u, .source = HAL_CLOCK_HOST};
}

bool hal_fault_last(hal_fault_record_t *out)
{
    if (S.have_fault) {
        *out = S.fault;
    }
    return S.have_fault;
}

void pdfs_sim_fault(int exception, uint32_t pc)
{
    if (!S.initialised) {
        return;
    }
    const uint32_t count = S.fault.count + 1u;
    S.fault = (hal_fault_record_t){.count = count, .exception = (uint8_t)exception, .pc = pc,
                                   .cfsr = exception == 3 ? 0u : 1u << 16, /* UNDEFINSTR-like */
                                   .hfsr = exception == 3 ? 1u << 30 : 0u, /* FORCED */
                                   .uptime_ms = hal_time_ms()};
    S.fault_pending = true;
    S.reset_counts[HAL_RESET_FAULT]++;
    board_boot(HAL_RESET_FAULT);
}

/* ---- board init ---------------------------------------------------------------------- */

void hal_init(uint32_t servo_rate_hz)
{
    sim_clock_mark_boot();
    if (hal_pwm_set_rate(servo_rate_hz) != 0) {
        S.servo_period_ns = 1000000000ull / 50u;
    }
    memset(S.pwm_pending, 0, sizeof S.pwm_pending);
    memset(S.pwm_out, 0, sizeof S.pwm_out);
    S.wdt_running = false;
    S.next_tick_ns = sim_clock_now_ns() + TICK_NS;
    S.next_sample_ns = sim_clock_now_ns() + SAMPLE_NS;
    S.next_servo_ns = sim_clock_now_ns() + S.servo_period_ns;
    S.next_loop_ns = sim_clock_now_ns();
}

/* Power-on / reset of the board: RAM state is rebuilt by pdfs_app_init(); the flash file, the
 * device models' physical inputs and the host side of the line are kept. */
static void board_boot(hal_reset_reason_t why)
{
    S.have_fault = S.fault_pending && why == HAL_RESET_FAULT;
    S.fault_pending = false;
    if (why == HAL_RESET_POWER_ON || why == HAL_RESET_BROWN_OUT) {
        S.fault.count = 0; /* RAM lost its contents */
    }
    S.reset_reason = why;
    S.pending_reset = -1;
    S.stall_until_ns = 0;
    sim_uart_reset_board_side();
    if (why == HAL_RESET_POWER_ON || why == HAL_RESET_BROWN_OUT) {
        /* the sensors lose power too; an MCU-only reset (watchdog, software, pin) leaves
         * them configured, and the drivers configure them again anyway */
        g_sim_mpu.bus.reset(&g_sim_mpu.bus);
        g_sim_ina.bus.reset(&g_sim_ina.bus);
    }
    S.in_app = true;
    pdfs_app_init();
    S.in_app = false;
}

/* ---- sim_api.h ----------------------------------------------------------------------- */

int pdfs_sim_api_version(void)
{
    return PDFS_SIM_API_VERSION;
}

int pdfs_sim_init(const char *flash_path, uint32_t seed)
{
    sim_flash_close();
    memset(S.reset_counts, 0, sizeof S.reset_counts);
    S.servo_frames = 0;
    sim_clock_restart();
    S.seed = seed;
    S.loop_period_ns = 100000ull;
    const int rc = sim_flash_open(flash_path);
    if (rc != 0) {
        S.initialised = false;
        return rc;
    }
    emul_mpu6050_setup(&g_sim_mpu, 0x68);
    emul_ina219_setup(&g_sim_ina, 0x40);
    sim_uart_reset_all();
    S.initialised = true;
    board_boot(HAL_RESET_POWER_ON);
    return 0;
}

void pdfs_sim_reset(int reason)
{
    if (!S.initialised) {
        return;
    }
    if (reason < 0 || reason >= (int)HAL_RESET_REASON_COUNT || reason == HAL_RESET_FAULT) {
        reason = HAL_RESET_PIN; /* a fault reset comes from pdfs_sim_fault, with its record */
    }
    S.reset_counts[reason]++;
    board_boot((hal_reset_reason_t)reason);
}

static uint64_t min3(uint64_t a, uint64_t b, uint64_t c)
{
    uint64_t m = a < b ? a : b;
    return m < c ? m : c;
}

void pdfs_sim_advance_us(uint32_t us)
{
    if (!S.initialised) {
        return;
    }
    const uint64_t end = sim_clock_now_ns() + (uint64_t)us * NS_PER_US;
    for (;;) {
        const uint64_t loop_at = S.next_loop_ns < S.stall_until_ns ? S.stall_until_ns
                                                                    : S.next_loop_ns;
        uint64_t t = min3(S.next_tick_ns, S.next_sample_ns, S.next_servo_ns);
        const uint64_t tu = sim_uart_next_event_ns();
        if (tu < t) {
            t = tu;
        }
        if (loop_at < t) {
            t = loop_at;
        }
        if (t > end) {
            break;
        }
        sim_clock_advance_to_ns(t);
        const uint64_t now = sim_clock_now_ns();
        /* UART first (highest interrupt priority on the board) */
        sim_uart_run_until(now);
        if (S.next_tick_ns <= now) {
            S.next_tick_ns += TICK_NS;
            if (S.wdt_running && now - S.wdt_last_kick_ns > S.wdt_timeout_ns) {
                S.reset_counts[HAL_RESET_WATCHDOG]++;
                board_boot(HAL_RESET_WATCHDOG);
                continue;
            }
            pdfs_app_isr_tick_1khz();
        } else if (S.next_servo_ns <= now) {
            S.next_servo_ns += S.servo_period_ns;
            memcpy(S.pwm_out, S.pwm_pending, sizeof S.pwm_out); /* latched at frame start */
            S.servo_frames++;
            pdfs_app_isr_servo_frame();
        } else if (S.next_sample_ns <= now) {
            S.next_sample_ns += SAMPLE_NS;
            pdfs_app_isr_sample_100hz();
        } else if (loop_at <= now) {
            S.next_loop_ns = now + S.loop_period_ns;
            S.in_app = true;
            pdfs_app_poll();
            S.in_app = false;
            if (S.pending_reset >= 0) {
                const int why = S.pending_reset;
                S.reset_counts[why]++;
                board_boot((hal_reset_reason_t)why);
            }
        }
    }
    sim_clock_advance_to_ns(end);
    sim_uart_run_until(sim_clock_now_ns());
}

uint64_t pdfs_sim_time_us(void)
{
    return sim_clock_now_ns() / NS_PER_US;
}

void pdfs_sim_servo_us(uint16_t out[3])
{
    for (unsigned j = 0; j < 3u; j++) {
        out[j] = S.pwm_out[j];
    }
}

void pdfs_sim_stall_ms(uint32_t ms)
{
    S.stall_until_ns = sim_clock_now_ns() + (uint64_t)ms * 1000000ull;
}

uint32_t pdfs_sim_reset_count(int reason)
{
    return (reason >= 0 && reason < (int)HAL_RESET_REASON_COUNT) ? S.reset_counts[reason] : 0u;
}

uint32_t pdfs_sim_servo_frame_count(void)
{
    return S.servo_frames;
}

void pdfs_sim_set_loop_period_us(uint32_t us)
{
    S.loop_period_ns = (uint64_t)(us == 0u ? 1u : us) * NS_PER_US;
}

void pdfs_sim_set_imu(const float specific_force[3], const float gyro[3], float temp_c)
{
    for (int i = 0; i < 3; i++) {
        g_sim_mpu.accel_ms2[i] = specific_force[i];
        g_sim_mpu.gyro_rad_s[i] = gyro[i];
    }
    g_sim_mpu.temp_c = temp_c;
}

void pdfs_sim_set_power(float bus_v, float current_a)
{
    g_sim_ina.bus_v = bus_v;
    g_sim_ina.current_a = current_a;
}

void pdfs_sim_fault_device(int device, int fault)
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
