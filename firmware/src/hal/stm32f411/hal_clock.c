/*
 * Clocks of the Black Pill (board.h): 25 MHz HSE -> PLL (M 12, N 96, P 2) -> SYSCLK 100 MHz;
 * AHB /1, APB1 /2 (50 MHz, timers 100), APB2 /1 (100 MHz). If the crystal does not start,
 * HSI 16 MHz -> PLL (M 8, N 100, P 2) -> 100 MHz; if the PLL does not lock, HSI alone.
 *
 * Whatever happened, the tree is then read back from RCC_CFGR and RCC_PLLCFGR as CMSIS's
 * SystemCoreClockUpdate does (SWS, the PLL source and factors, HPRE, PPRE1, PPRE2), and every
 * peripheral is set up from those numbers. Under QEMU (netduinoplus2: RCC unimplemented,
 * reads 0) this gives HSI 16 MHz with every prescaler 1, which is what a real F411 runs at
 * when nothing was switched.
 */
#include <stdbool.h>
#include <stdint.h>

#include "board.h"
#include "stm32f411_regs.h"

#define CLOCK_WAIT_LOOPS 500000u /* HSE / PLL start-up: a few ms at most (datasheet 6.3.6) */

static hal_clock_info_t g_clocks;
static uint32_t g_tim_apb1_hz;

static bool wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    for (uint32_t i = 0; i < CLOCK_WAIT_LOOPS; i++) {
        if ((*reg & mask) == want) {
            return true;
        }
    }
    return false;
}

static uint32_t ahb_div(uint32_t hpre)
{
    static const uint16_t div[8] = {2u, 4u, 8u, 16u, 64u, 128u, 256u, 512u};
    return (hpre & 8u) ? div[hpre & 7u] : 1u;
}

static uint32_t apb_div(uint32_t ppre)
{
    return (ppre & 4u) ? (2u << (ppre & 3u)) : 1u;
}

void board_clock_tree(uint32_t cfgr, uint32_t pllcfgr, hal_clock_info_t *out)
{
    const uint32_t sws = cfgr & RCC_CFGR_SWS_MASK;
    uint32_t sysclk = BOARD_HSI_HZ;
    uint8_t source = HAL_CLOCK_HSI;
    if (sws == RCC_CFGR_SWS_HSE) {
        sysclk = BOARD_HSE_HZ;
        source = HAL_CLOCK_HSE;
    } else if (sws == RCC_CFGR_SWS_PLL) {
        const bool hse = (pllcfgr & RCC_PLLCFGR_SRC_HSE) != 0u;
        const uint32_t m = pllcfgr & RCC_PLLCFGR_M_MASK;
        const uint32_t n = (pllcfgr >> RCC_PLLCFGR_N_SHIFT) & RCC_PLLCFGR_N_MASK;
        const uint32_t p = 2u * (((pllcfgr >> RCC_PLLCFGR_P_SHIFT) & 3u) + 1u);
        const uint32_t in = hse ? BOARD_HSE_HZ : BOARD_HSI_HZ;
        /* M 2..63 and N 50..432 when valid; a nonsense read still gives a defined number */
        sysclk = m ? (uint32_t)(((uint64_t)in / m * n) / p) : in;
        source = hse ? HAL_CLOCK_HSE_PLL : HAL_CLOCK_HSI_PLL;
    }
    out->sysclk_hz = sysclk;
    out->hclk_hz = sysclk / ahb_div((cfgr >> RCC_CFGR_HPRE_SHIFT) & 0xFu);
    out->pclk1_hz = out->hclk_hz / apb_div((cfgr >> RCC_CFGR_PPRE1_SHIFT) & 7u);
    out->pclk2_hz = out->hclk_hz / apb_div((cfgr >> RCC_CFGR_PPRE2_SHIFT) & 7u);
    out->source = source;
}

void board_clock_init(void)
{
    bool hse_failed = false, pll_failed = false;
    RCC_APB1ENR |= RCC_APB1ENR_PWR;
    PWR_CR = (PWR_CR & ~(3u << 14)) | PWR_CR_VOS_SCALE1; /* 100 MHz needs scale 1 (5.1.3) */
    FLASH_ACR = FLASH_ACR_LATENCY_3WS | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN;
    RCC_CFGR = RCC_CFGR_PPRE1_DIV2; /* AHB /1, APB1 /2 (<= 50 MHz), APB2 /1, still on HSI */

    uint32_t pllcfgr;
    RCC_CR |= RCC_CR_HSEON;
    if (wait_set(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY)) {
        /* 25 MHz / 12 = 2.08 MHz VCO input (0.95..2.1), x96 = 200 MHz, /2 = 100 MHz, Q 4 */
        pllcfgr = RCC_PLLCFGR_SRC_HSE | 12u | (96u << 6) | (0u << 16) | (4u << 24);
    } else {
        hse_failed = true;
        RCC_CR &= ~RCC_CR_HSEON;
        /* 16 MHz / 8 = 2 MHz, x100 = 200 MHz, /2 = 100 MHz */
        pllcfgr = 8u | (100u << 6) | (0u << 16) | (4u << 24);
    }
    RCC_CR &= ~RCC_CR_PLLON;
    (void)wait_set(&RCC_CR, RCC_CR_PLLRDY, 0u);
    RCC_PLLCFGR = pllcfgr;
    RCC_CR |= RCC_CR_PLLON;
    if (wait_set(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        RCC_CFGR = (RCC_CFGR & ~3u) | RCC_CFGR_SW_PLL;
        (void)wait_set(&RCC_CFGR, RCC_CFGR_SWS_MASK, RCC_CFGR_SWS_PLL);
    } else {
        pll_failed = true; /* stay on HSI 16 MHz: slow, but alive and at the right baud */
    }
    const uint32_t cfgr = RCC_CFGR;
    board_clock_tree(cfgr, RCC_PLLCFGR, &g_clocks);
    g_tim_apb1_hz = apb_div((cfgr >> RCC_CFGR_PPRE1_SHIFT) & 7u) == 1u ? g_clocks.pclk1_hz : 2u * g_clocks.pclk1_hz;
    g_clocks.hse_failed = hse_failed;
    g_clocks.pll_failed = pll_failed;
}

const hal_clock_info_t *board_clocks(void)
{
    return &g_clocks;
}

uint32_t board_tim_apb1_hz(void)
{
    return g_tim_apb1_hz;
}

void hal_clock_info(hal_clock_info_t *out)
{
    *out = g_clocks;
}
