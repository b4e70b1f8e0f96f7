/*
 * Entry points that bench/firmware_cost.py calls inside unicorn (Cortex-M4, the real ARM
 * build of firmware/src/core with the board's compiler flags). Each bench_* function is
 * one measured unit; bench_setup() prepares the state and is not measured.
 *
 *   bench_infer()         pdfs_policy_infer() of the compiled-in policy on g_obs
 *   bench_cpg_servo()     one 1 kHz tick (pdfs_ctl_tick_1ms: CPG step, trial checks) and one
 *                         servo frame (pdfs_ctl_servo_frame: angles, joint limit, pulses)
 *   bench_sample_frame()  one 100 Hz sample (pdfs_ctl_sample_100hz: MPU-6050 burst + INA219
 *                         reads through the drivers, health, obs accumulators, telemetry
 *                         snapshot) and its TELEMETRY frame (pdfs_ctl_flush: encode,
 *                         CRC-16, COBS, whole-frame write into the UART TX ring)
 */
#include <string.h>

#include "pdfs/control.h"
#include "pdfs/link.h"
#include "pdfs/policy.h"

float g_obs[PDFS_OBS_DIM];
float g_act[PDFS_ACT_DIM];
int8_t g_codes[64 + 64 + 3 + 64];
int32_t g_status;
uint32_t g_now_us;

static pdfs_policy_t g_policy;
static pdfs_ctl_t g_ctl;
static pdfs_link_t g_link;

void bench_hal_reset(void);

int bench_setup(void)
{
    bench_hal_reset();
    g_status = pdfs_policy_load(&g_policy, pdfs_policy_default_blob, pdfs_policy_default_blob_len);
    if (g_status != 0) {
        return g_status;
    }
    g_now_us = 1000u;
    pdfs_ctl_init(&g_ctl, 0, g_now_us);
    pdfs_link_init(&g_link);
    pdfs_ctl_flush(&g_ctl, &g_link); /* the boot events */
    /* swimming: an open-loop gait at 3 Hz, 25 deg, 5 deg bias, converged */
    pdfs_gait_t g = {3.0f, 25.0f * 0.0174532925f, 5.0f * 0.0174532925f};
    (void)pdfs_cpg_queue(&g_ctl.cpg, g);
    for (int i = 0; i < 1500; i++) {
        g_now_us += 1000u;
        pdfs_ctl_tick_1ms(&g_ctl, g_now_us);
    }
    return g_ctl.imu.fault || g_ctl.pwr.fault ? -1 : 0;
}

int bench_infer(void)
{
    return pdfs_policy_infer(&g_policy, g_obs, g_act, g_codes);
}

int bench_infer_plain(void)
{
    return pdfs_policy_infer(&g_policy, g_obs, g_act, NULL);
}

int bench_cpg_servo(void)
{
    uint16_t us[3];
    g_now_us += 1000u;
    pdfs_ctl_tick_1ms(&g_ctl, g_now_us);
    pdfs_ctl_servo_frame(&g_ctl, us);
    return us[0];
}

int bench_sample_frame(void)
{
    g_now_us += 10000u;
    pdfs_ctl_sample_100hz(&g_ctl, g_now_us);
    pdfs_ctl_flush(&g_ctl, &g_link);
    return (int)g_link.tx_frames;
}
