/*
 * Portable application entry points. The board's main() (hal/<board>/main_board.c) calls
 * pdfs_app_init() then pdfs_app_poll() forever; the simulation HAL (hal/sim) calls them from
 * pdfs_sim_init / pdfs_sim_advance_us. The app never owns main(). The timer interrupt
 * handlers below are called by the HAL (hal/hal.h).
 */
#ifndef PDFS_APP_H
#define PDFS_APP_H

#include "pdfs/commands.h"
#include "pdfs/control.h"
#include "pdfs/link.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Boot: HAL, control core (sensors, policy), watchdog. */
void pdfs_app_init(void);
/* One main-loop iteration: UART bytes -> frames -> commands, queued output -> UART,
 * watchdog reload. Never blocks. */
void pdfs_app_poll(void);

/* Interrupt handlers, called by the HAL's timers. */
void pdfs_app_isr_tick_1khz(void);
void pdfs_app_isr_sample_100hz(void);
void pdfs_app_isr_servo_frame(void);

/* The application's state (tests and the emulator's white-box checks read it). */
typedef struct {
    pdfs_ctl_t ctl;
    pdfs_link_t link;
    pdfs_cmd_state_t cmd;
    uint32_t rx_lost_reported;
    volatile uint8_t ready; /* pdfs_app_init finished: the ISRs may run the control core */
} pdfs_app_t;
extern pdfs_app_t g_pdfs_app;

#ifdef __cplusplus
}
#endif
#endif /* PDFS_APP_H */
