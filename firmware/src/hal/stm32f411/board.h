/*
 * Private to the board HAL (hal/stm32f411): what its files share and nothing outside
 * needs. The clock tree is the one source of truth for every peripheral clock: the UART
 * baud divisor, the I2C timing and the timer prescalers are computed from it, so that after
 * a fallback to the internal oscillator (no crystal, PLL not locking, or QEMU, whose RCC
 * reads 0) the link still runs at HAL_UART_BAUD and the timers at their rates.
 */
#ifndef PDFS_BOARD_H
#define PDFS_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "hal/hal.h"

#define BOARD_HSE_HZ 25000000u /* the Black Pill's crystal */
#define BOARD_HSI_HZ 16000000u /* RM0383 6.2.2 */

/* Starts the clocks (HSE -> PLL 100 MHz, else HSI -> PLL, else HSI alone), then reads the
 * tree back from RCC (board_clocks). Every wait is bounded. */
void board_clock_init(void);

/* The tree as the registers say it runs (computed once by board_clock_init). */
const hal_clock_info_t *board_clocks(void);

/* TIM2..5 (APB1) kernel clock: PCLK1, or 2 x PCLK1 when the APB1 prescaler is not 1 (6.2). */
uint32_t board_tim_apb1_hz(void);

/* The tree from register values (pure: tests and board_clock_init share it). */
void board_clock_tree(uint32_t cfgr, uint32_t pllcfgr, hal_clock_info_t *out);

void board_uart_init(void);
void board_i2c_init(void);
/* Takes the fault record left by the previous boot's handler (if its checksum holds) as
 * hal_fault_last's answer, clears the pending mark, and enables the configurable fault
 * handlers (MemManage, BusFault, UsageFault) so they are not escalated to HardFault. */
void board_fault_init(void);
/* A record was pending at this boot: the software reset that follows was the handler's. */
bool board_fault_pending(void);
/* The firmware asked for the reset this boot follows (hal_system_reset marks it in .noinit):
 * the reset reason when RCC_CSR holds no flag (QEMU, or flags a debugger cleared). */
bool board_sw_reset_requested(void);
void board_note_sw_reset(void);

#endif /* PDFS_BOARD_H */
