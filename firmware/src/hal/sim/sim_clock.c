/*
 * The simulated board's clock (sim_clock.h) and the HAL's time functions on it.
 */
#include "sim_clock.h"

#include "hal/hal.h"

#define NS_PER_US 1000ull
#define NS_PER_MS 1000000ull

sim_clock_t g_sim_clock;

void sim_clock_restart(void)
{
    g_sim_clock.now_ns = 0;
    g_sim_clock.boot_ns = 0;
}

void sim_clock_mark_boot(void)
{
    g_sim_clock.boot_ns = g_sim_clock.now_ns;
}

/* ---- hal.h --------------------------------------------------------------------------- */

uint32_t hal_time_us(void)
{
    return (uint32_t)((g_sim_clock.now_ns - g_sim_clock.boot_ns) / NS_PER_US);
}

uint32_t hal_time_ms(void)
{
    return (uint32_t)((g_sim_clock.now_ns - g_sim_clock.boot_ns) / NS_PER_MS);
}
