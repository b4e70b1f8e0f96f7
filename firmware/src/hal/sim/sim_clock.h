/*
 * The simulated board's one clock: virtual time in nanoseconds since pdfs_sim_init, and the
 * instant of the last boot (hal_time_us / hal_time_ms count from it).
 *
 * Every other unit of the simulation HAL reads or spends time here and nowhere else:
 * sim_uart.c stamps byte completions with sim_clock_now_ns(); sim_i2c.c and sim_flash.c
 * spend the bus and flash time of a HAL call with sim_clock_consume_ns() (events due
 * meanwhile run late, as on a busy CPU); sim_hal.c, the scheduler, moves the clock to the
 * next event with sim_clock_advance_to_ns(). This unit calls none of them.
 */
#ifndef PDFS_SIM_CLOCK_H
#define PDFS_SIM_CLOCK_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The clock's state: sim_clock.c defines it; every unit reads and moves it only through the
 * functions below (inline: the scheduler's loop calls them at every event). */
typedef struct {
    uint64_t now_ns;  /* virtual time now, ns since pdfs_sim_init */
    uint64_t boot_ns; /* the last boot's instant */
} sim_clock_t;
extern sim_clock_t g_sim_clock;

/* Virtual time now (ns since pdfs_sim_init). */
static inline uint64_t sim_clock_now_ns(void)
{
    return g_sim_clock.now_ns;
}

/* Time spent by the CPU inside a HAL call (bus transfers, flash programming). */
static inline void sim_clock_consume_ns(uint64_t ns)
{
    g_sim_clock.now_ns += ns;
}

/* The scheduler reached an event at t (no effect if the clock is already past t). */
static inline void sim_clock_advance_to_ns(uint64_t t_ns)
{
    if (t_ns > g_sim_clock.now_ns) {
        g_sim_clock.now_ns = t_ns;
    }
}

/* Power-on of the simulation: time 0. */
void sim_clock_restart(void);
/* The board boots now: hal_time_us / hal_time_ms restart from 0. */
void sim_clock_mark_boot(void);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_SIM_CLOCK_H */
