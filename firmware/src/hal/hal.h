/*
 * HAL contract: everything the portable firmware (firmware/src/core, firmware/src/app) needs
 * from a target. Two implementations: hal/stm32f411 (the Black Pill board, registers) and
 * hal/sim (the host build used by the unit tests and the emulator, sim_api.h).
 *
 * Rules every implementation keeps:
 *  - No call blocks without a deadline. I2C transfers take a timeout and return
 *    PDFS_E_TIMEOUT / PDFS_E_NACK / PDFS_E_BUS; a NACKing or bus-holding device never hangs
 *    the caller for longer than the timeout given.
 *  - UART RX is interrupt fed into a ring buffer (bytes that do not fit are counted, not
 *    blocking); UART TX takes whole frames or nothing (hal_uart_write returns
 *    PDFS_E_NOSPACE and writes nothing when the ring lacks room).
 *  - The HAL owns the timer interrupts and calls the application's handlers (app.h):
 *    pdfs_app_isr_tick_1khz() every 1 ms, pdfs_app_isr_sample_100hz() every 10 ms,
 *    pdfs_app_isr_servo_frame() at the start of every servo PWM frame. Priorities on the
 *    board: UART > 1 kHz tick > servo frame > 100 Hz sample (the sampling handler does
 *    I2C with timeouts and may be preempted).
 *  - No heap. Nothing here knows about the protocol or the CPG.
 */
#ifndef PDFS_HAL_H
#define PDFS_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- board-wide -------------------------------------------------------------------- */

/* Clocks (board: 100 MHz SYSCLK from the 25 MHz HSE), GPIO, microsecond timer, UART at
 * HAL_UART_BAUD, I2C1 at 400 kHz, PWM at the given servo frame rate, flash access.
 * Starts the timer interrupts last. Safe to call again after a (simulated) reset. */
void hal_init(uint32_t servo_rate_hz);

/* Free-running microsecond time since boot (wraps after ~71 min: compare with
 * subtraction, `(uint32_t)(now - then)`). */
uint32_t hal_time_us(void);
/* Milliseconds since boot (wraps after ~49 days). */
uint32_t hal_time_ms(void);

/* Critical sections: disable interrupts, return the previous state; nestable. */
uint32_t hal_irq_save(void);
void hal_irq_restore(uint32_t state);

/* The target, for HEALTH: board ("blackpill_f411ce", "emulator") and MCU ("STM32F411CE",
 * "host") names, NUL-terminated, at most 16 and 12 characters. */
const char *hal_board_name(void);
const char *hal_mcu_name(void);

/* Status LED (board PC13); no-op in the simulation. */
void hal_led_set(bool on);

/* ---- servo PWM --------------------------------------------------------------------- */

#define HAL_SERVO_CHANNELS 3u
#define HAL_SERVO_RATE_MIN_HZ 50u
#define HAL_SERVO_RATE_MAX_HZ 333u

/* Frame rate of all servo channels (50..333 Hz); PDFS_E_ARG outside. Takes effect at the
 * next frame; the servo frame interrupt follows the new rate. */
PDFS_MUST_CHECK int hal_pwm_set_rate(uint32_t hz);
/* Pulse width of one channel in microseconds, latched at the start of the next frame;
 * 0 disables the output (line held low). The HAL clamps to the frame period. */
void hal_pwm_set_us(unsigned channel, uint16_t pulse_us);

/* ---- I2C (master, 7-bit addresses) ------------------------------------------------- */

#define HAL_I2C_TIMEOUT_US 1000u /* default deadline for one whole transfer */

/* Write wn bytes, then (if rn > 0) repeated start and read rn bytes. Every wait on the bus
 * ends at the deadline (timeout_us after the call): PDFS_E_TIMEOUT, PDFS_E_NACK (address or
 * data not acknowledged), PDFS_E_BUS (bus error, arbitration lost). On error the bus is
 * released (STOP, and on the board a peripheral reset if SCL/SDA stay low). */
PDFS_MUST_CHECK int hal_i2c_write_read(uint8_t addr7, const uint8_t *w, size_t wn, uint8_t *r,
                                       size_t rn, uint32_t timeout_us);

/* ---- UART -------------------------------------------------------------------------- */

#ifndef HAL_UART_BAUD
#define HAL_UART_BAUD 115200u
#endif
#ifndef HAL_UART_RX_RING
#define HAL_UART_RX_RING 512u
#endif
#ifndef HAL_UART_TX_RING
#define HAL_UART_TX_RING 512u
#endif

/* Bytes received so far (from the RX interrupt's ring), up to max. Never blocks. */
size_t hal_uart_read(uint8_t *buf, size_t max);
/* Queue n bytes for transmission, all or nothing: PDFS_E_NOSPACE (nothing queued) when the
 * TX ring lacks room for all of them. The TX interrupt (or DMA) drains the ring. */
PDFS_MUST_CHECK int hal_uart_write(const uint8_t *buf, size_t n);
/* Room left in the TX ring, bytes. */
size_t hal_uart_tx_free(void);
/* Bytes not yet on the wire (in the ring or still being shifted out); 0 = TX idle. */
size_t hal_uart_tx_pending(void);
/* RX bytes lost since boot because the ring was full (or a hardware overrun). */
uint32_t hal_uart_rx_lost(void);

/* ---- flash: the policy sector ------------------------------------------------------ */

/* Board: sector 4, 0x08010000, 64 KiB. Simulation: a file (sim_api.h, pdfs_sim_init). */
#define HAL_FLASH_POLICY_SIZE 65536u

/* Memory-mapped read view of the sector (erased bytes read 0xFF). 4-byte aligned. */
const uint8_t *hal_flash_policy_base(void);
/* Erase the whole sector (board: up to ~1.1 s; the caller kicks the watchdog before). */
PDFS_MUST_CHECK int hal_flash_policy_erase(void);
/* Program n bytes at offset (offset and n multiples of 4, inside the sector, target bytes
 * erased). Verifies what was written: PDFS_E_FLASH on any mismatch or error. */
PDFS_MUST_CHECK int hal_flash_policy_write(uint32_t offset, const void *data, size_t n);

/* ---- watchdog and reset ------------------------------------------------------------ */

/* protocol.md reset reasons */
typedef enum {
    HAL_RESET_POWER_ON = 0,
    HAL_RESET_WATCHDOG = 1,
    HAL_RESET_SOFTWARE = 2,
    HAL_RESET_PIN = 3,
    HAL_RESET_BROWN_OUT = 4,
    HAL_RESET_UNKNOWN = 5, /* no reset flag set (the board cannot tell: never guessed) */
    HAL_RESET_FAULT = 6,   /* a fault handler recorded a fault and reset (hal_fault_last) */
} hal_reset_reason_t;

#define HAL_RESET_REASON_COUNT 7u

#define HAL_WATCHDOG_TIMEOUT_MS 2000u

/* Why the board last reset (board: RCC_CSR flags, read once at boot and then cleared). */
hal_reset_reason_t hal_reset_reason(void);
/* Start the independent watchdog (cannot be stopped once started). */
void hal_watchdog_start(uint32_t timeout_ms);
/* Reload the watchdog. */
void hal_watchdog_kick(void);
/* Software reset (reported as HAL_RESET_SOFTWARE). On the board this does not return; the
 * simulation performs the reset when the main loop iteration that called it returns. */
void hal_system_reset(void);

/* ---- clocks and faults (reported in HEALTH, protocol.md) --------------------------- */

/* Where SYSCLK comes from, as the clock tree actually runs (board: read back from RCC). */
typedef enum {
    HAL_CLOCK_HSE_PLL = 0, /* crystal -> PLL: the intended 100 MHz */
    HAL_CLOCK_HSI_PLL = 1, /* the crystal did not start: internal RC -> PLL */
    HAL_CLOCK_HSI = 2,     /* the PLL did not lock either: internal RC alone (16 MHz) */
    HAL_CLOCK_HSE = 3,     /* crystal alone (not configured by this firmware) */
    HAL_CLOCK_HOST = 4,    /* the simulation: no clock tree */
} hal_clock_source_t;

typedef struct {
    uint32_t sysclk_hz, hclk_hz, pclk1_hz, pclk2_hz;
    uint8_t source;     /* hal_clock_source_t */
    bool hse_failed;    /* the crystal was asked for and did not become ready */
    bool pll_failed;    /* the PLL was asked for and did not lock */
} hal_clock_info_t;

/* The clock tree computed from the registers (as CMSIS's SystemCoreClockUpdate), after
 * hal_init; the same numbers the UART, I2C and timer set-up used. */
void hal_clock_info(hal_clock_info_t *out);

/* A fault (HardFault, MemManage, BusFault, UsageFault) recorded by the board's handlers in
 * memory that survives the reset they then perform (protocol.md HEALTH). */
typedef struct {
    uint32_t count;      /* faults since power-on (this one included) */
    uint8_t exception;   /* 3 HardFault, 4 MemManage, 5 BusFault, 6 UsageFault */
    uint32_t pc, lr, psr; /* the stacked frame of the faulting context (0 if the stack was bad) */
    uint32_t cfsr, hfsr, mmfar, bfar; /* SCB fault status and address registers */
    uint32_t uptime_ms;  /* hal_time_ms() when it happened */
} hal_fault_record_t;

/* The fault that caused the last reset, if any: copies it and returns true (from boot on,
 * until the next fault); false after any other reset. */
bool hal_fault_last(hal_fault_record_t *out);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_HAL_H */
