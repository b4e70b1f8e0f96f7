/*
 * The simulated board's clock (sim_clock.h) and the HAL's time functions on it.
 */
#include "sim_clock.h"

#include "hal/hal.h"

#define NS_PER_US 1000ull
#define NS_PER_MS 1000000ull

static uint64_t g_now_ns;
static uint64_t g_boot_ns;

uint64_t sim_clock_now_ns(void)
{
    return g_now_ns;
}

void sim_clock_consume_ns(uint64_t ns)
{
    g_now_ns += ns;
}

void sim_clock_advance_to_ns(uint64_t t_ns)
{
    if (t_ns > g_now_ns) {
        g_now_ns = t_ns;
    }
}

void sim_clock_restart(void)
{
    g_now_ns = 0;
    g_boot_ns = 0;
}

void sim_clock_mark_boot(void)
{
    g_boot_ns = g_now_ns;
}

/* ---- hal.h --------------------------------------------------------------------------- */

uint32_t hal_time_us(void)
{
    return (uint32_t)((g_now_ns - g_boot_ns) / NS_PER_US);
}

uint32_t hal_time_ms(void)
{
    return (uint32_t)((g_now_ns - g_boot_ns) / NS_PER_MS);
}
