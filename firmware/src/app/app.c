/* The portable main loop and timer handlers; see app.h. */
#include "pdfs/app.h"

#include <string.h>

#include "hal/hal.h"

pdfs_app_t g_pdfs_app;

#define RX_BYTES_PER_POLL 128u

static void kick(void)
{
    hal_watchdog_kick();
}

void pdfs_app_init(void)
{
    pdfs_app_t *a = &g_pdfs_app;
    a->ready = 0;
    memset(a, 0, sizeof *a);
    hal_init(200u); /* the servo_rate_hz default (params.c); PARAM_SET changes it */
    const hal_reset_reason_t why = hal_reset_reason();
    pdfs_link_init(&a->link);
    /* protocol.md, Framing: the first byte after every boot is a lone delimiter, so that a
     * frame the reset cut off ends here and the BOOT event queued below arrives intact
     * (the TX ring is empty after a reset: this cannot fail) */
    (void)pdfs_link_send_delimiter(&a->link);
    pdfs_ctl_init(&a->ctl, (uint8_t)why, hal_time_us());
    hal_fault_record_t fault;
    if (hal_fault_last(&fault)) { /* after BOOT: why the last reset happened (HEALTH has it all) */
        pdfs_ctl_event(&a->ctl, PDFS_EVT_FAULT, fault.exception, hal_time_us());
    }
    a->rx_lost_reported = hal_uart_rx_lost();
    hal_watchdog_start(HAL_WATCHDOG_TIMEOUT_MS);
    a->ready = 1;
}

void pdfs_app_poll(void)
{
    pdfs_app_t *a = &g_pdfs_app;
    uint8_t rx[RX_BYTES_PER_POLL];
    pdfs_frame_t frame;

    hal_watchdog_kick();
    const size_t n = hal_uart_read(rx, sizeof rx);
    for (size_t i = 0; i < n; i++) {
        if (pdfs_link_feed(&a->link, rx[i], &frame) == 1) {
            pdfs_cmd_handle(&a->cmd, &a->ctl, &a->link, &frame, hal_time_us(), kick);
        }
    }
    const uint32_t lost = hal_uart_rx_lost();
    if (lost != a->rx_lost_reported) {
        pdfs_ctl_event(&a->ctl, PDFS_EVT_RX_OVERFLOW, (int32_t)(lost - a->rx_lost_reported),
                       hal_time_us());
        a->rx_lost_reported = lost;
    }
    pdfs_ctl_poll(&a->ctl, hal_time_us());
    if (!a->cmd.reboot_requested) {
        pdfs_ctl_flush(&a->ctl, &a->link); /* after a REBOOT ACK: let the line drain */
    }

    if (a->cmd.reboot_requested && hal_uart_tx_pending() == 0u) {
        /* the ACK is on the wire */
        a->cmd.reboot_requested = false;
        hal_system_reset();
    }
    hal_led_set(a->ctl.state == PDFS_STATE_TRIAL);
}

void pdfs_app_isr_tick_1khz(void)
{
    if (g_pdfs_app.ready) {
        pdfs_ctl_tick_1ms(&g_pdfs_app.ctl, hal_time_us());
    }
}

void pdfs_app_isr_sample_100hz(void)
{
    if (g_pdfs_app.ready) {
        pdfs_ctl_sample_100hz(&g_pdfs_app.ctl, hal_time_us());
    }
}

void pdfs_app_isr_servo_frame(void)
{
    if (g_pdfs_app.ready) {
        uint16_t us[3];
        pdfs_ctl_servo_frame(&g_pdfs_app.ctl, us);
        for (unsigned j = 0; j < 3u; j++) {
            hal_pwm_set_us(j, us[j]);
        }
    }
}
