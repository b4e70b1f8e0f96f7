/* Device control core: the trial state machine (decisions at trial start and at the lead
 * oscillator's wrap, the 1 kHz tick with its horizon, host-timeout and loop-stall failsafes),
 * init, the servo frame and the state flags; see pdfs/control.h. The other rooms of the core
 * are listed in control_internal.h. */
#include "pdfs/control.h"

#include <math.h>
#include <string.h>

#include "hal/hal.h"
#include "control_internal.h"

void ctl_apply_params(pdfs_ctl_t *c)
{
    pdfs_servo_cal_from_params(&c->cal, &c->params);
    const float a = pdfs_params_value(&c->params, PDFS_PARAM_CPG_GAIN);
    pdfs_cpg_set_gains(&c->cpg, a, 2.0f * a, pdfs_params_value(&c->params, PDFS_PARAM_CPG_COUPLING));
}

void pdfs_ctl_init(pdfs_ctl_t *c, uint8_t reset_reason, uint32_t now_us)
{
    memset(c, 0, sizeof *c);
    c->reset_reason = reset_reason;
    pdfs_params_defaults(&c->params);
    pdfs_cpg_init(&c->cpg, PDFS_CPG_GAIN_DEFAULT, PDFS_CPG_STOP_GAIN_DEFAULT,
                  PDFS_CPG_COUPLING_DEFAULT);
    ctl_apply_params(c);
    pdfs_obs_init(&c->obs);
    c->state = PDFS_STATE_IDLE;
    c->t_host_rx_us = now_us;
    ctl_sensor_init_imu(c);
    ctl_sensor_init_pwr(c);
    if (c->imu.fault || c->pwr.fault) {
        c->state = PDFS_STATE_FAULT;
    }
    pdfs_policy_store_init(&c->policy);
    /* servo outputs: the rest pose until the first frame */
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    pdfs_servo_update(&c->cal, zero, &c->servo);

    pdfs_ctl_event(c, PDFS_EVT_BOOT, reset_reason, now_us);
    pdfs_ctl_event(c, PDFS_EVT_POLICY_ACTIVE, c->policy.source, now_us);
    if (c->imu.fault) {
        pdfs_ctl_event(c, PDFS_EVT_SENSOR_FAULT, 0, now_us);
    }
    if (c->pwr.fault) {
        pdfs_ctl_event(c, PDFS_EVT_SENSOR_FAULT, 1, now_us);
    }
}

/* ---- trial state machine ------------------------------------------------------------ */

bool pdfs_ctl_in_trial(const pdfs_ctl_t *c)
{
    return c->state == PDFS_STATE_TRIAL;
}

void ctl_end_trial(pdfs_ctl_t *c, int reason, uint32_t now_us)
{
    if (c->state != PDFS_STATE_TRIAL) {
        return;
    }
    pdfs_cpg_stop(&c->cpg);
    c->state = PDFS_STATE_RAMP_DOWN;
    c->host_pending = false;
    c->stale = false; /* STALE_FIX describes decisions: none outside a trial */
    c->last_end = (uint8_t)(reason + 1);
    pdfs_ctl_event(c, PDFS_EVT_TRIAL_ENDED, reason, now_us);
}

/* a failsafe fired: a trial ends with `reason`, a gait outside a trial ramps to rest too */
void ctl_failsafe_stop(pdfs_ctl_t *c, int reason, uint32_t now_us)
{
    if (c->state == PDFS_STATE_TRIAL) {
        ctl_end_trial(c, reason, now_us);
    } else {
        pdfs_cpg_stop(&c->cpg);
    }
}

/* A decision point: trial start or a lead wrap (interrupt context, or main with
 * interrupts masked). */
void ctl_decide(pdfs_ctl_t *c, uint32_t now_us, bool at_start)
{
    float obs[PDFS_OBS_N];
    pdfs_obs_compute(&c->obs, now_us, obs);
    const bool stale = obs[PDFS_OBS_FIX_AGE] * 1000.0f >
                       pdfs_params_value(&c->params, PDFS_PARAM_FIX_STALE_MS);
    if (stale != c->stale) {
        pdfs_ctl_event(c, stale ? PDFS_EVT_STALE_FIX : PDFS_EVT_FIX_OK, 0, now_us);
        c->stale = stale;
    }
    uint8_t decided_by;
    pdfs_gait_t g;
    switch (c->mode) {
    case PDFS_MODE_ONBOARD:
        if (stale || !c->policy.has_active) {
            decided_by = PDFS_DECIDED_HELD_STALE; /* hold the last action */
            break;
        }
        {
            float a[3];
            (void)pdfs_policy_infer(&c->policy.active, obs, a, NULL);
            for (int i = 0; i < 3; i++) {
                /* the kernel clips; a non-finite value would be a kernel bug: hold 0 */
                c->action[i] = isfinite(a[i]) ? (a[i] > 1.0f ? 1.0f : (a[i] < -1.0f ? -1.0f : a[i]))
                                              : 0.0f;
            }
        }
        ctl_policy_action_to_gait(c, c->action, &g);
        c->clamped |= pdfs_cpg_apply(&c->cpg, g);
        decided_by = PDFS_DECIDED_ONBOARD;
        break;
    case PDFS_MODE_HOST:
        if (stale) {
            /* hold the last action for this cycle, as onboard: a late action the CPG took
             * at this wrap is undone, SET_ACTION is refused (E_FIX_STALE) until a decision
             * with a fresh fix */
            if (c->host_pending) {
                pdfs_ctl_action_to_gait(c->action, &g);
                c->clamped |= pdfs_cpg_apply(&c->cpg, g);
                c->host_pending = false;
            }
            decided_by = PDFS_DECIDED_HELD_STALE;
            c->host_acted = false;
            break;
        }
        decided_by = (at_start || c->host_acted) ? PDFS_DECIDED_HOST : PDFS_DECIDED_HELD_LATE;
        if (c->host_pending) { /* a late action: the CPG applied it at this wrap */
            memcpy(c->action, c->host_pending_action, sizeof c->action);
            c->host_pending = false;
        }
        c->host_acted = false;
        break;
    default: /* open loop */
        if (at_start) {
            c->clamped |= pdfs_cpg_apply(&c->cpg, c->open_loop_gait);
        }
        pdfs_ctl_gait_to_action(&c->open_loop_gait, c->action);
        decided_by = PDFS_DECIDED_OPEN_LOOP;
        break;
    }
    c->t_wrap_us = now_us;
    ctl_push_cycle(c, now_us, decided_by, obs);
    pdfs_obs_decided(&c->obs, now_us, c->action);
}

/* a gait is commanded (SET_GAIT outside a trial, or what a trial set): not stopping */
static bool gait_commanded(const pdfs_ctl_t *c)
{
    return c->cpg.tgt_r > 0.0f || c->cpg.has_pending;
}

void pdfs_ctl_tick_1ms(pdfs_ctl_t *c, uint32_t now_us)
{
    const bool wrapped = pdfs_cpg_step(&c->cpg);

    if (c->state == PDFS_STATE_TRIAL) {
        if ((uint32_t)(now_us - c->t_start_us) >= c->horizon_us) {
            ctl_end_trial(c, PDFS_END_HORIZON, now_us);
        } else if ((uint32_t)(now_us - c->t_host_rx_us) >=
                   (uint32_t)pdfs_params_value(&c->params, PDFS_PARAM_HOST_TIMEOUT_MS) * 1000u) {
            c->host_timeout_flag = true;
            pdfs_ctl_event(c, PDFS_EVT_HOST_TIMEOUT, 0, now_us);
            ctl_end_trial(c, PDFS_END_HOST_TIMEOUT, now_us);
        } else if (wrapped) {
            c->cycle++;
            ctl_decide(c, now_us, false);
        }
    } else {
        if (c->state == PDFS_STATE_RAMP_DOWN && pdfs_cpg_at_rest(&c->cpg)) {
            c->state = (c->imu.fault || c->pwr.fault) ? PDFS_STATE_FAULT : PDFS_STATE_IDLE;
        }
        /* outside a trial too: a gait from SET_GAIT never swims unwatched (protocol.md,
         * Failsafes) */
        if (gait_commanded(c) &&
            (uint32_t)(now_us - c->t_host_rx_us) >=
                (uint32_t)pdfs_params_value(&c->params, PDFS_PARAM_HOST_TIMEOUT_MS) * 1000u) {
            c->host_timeout_flag = true;
            pdfs_ctl_event(c, PDFS_EVT_HOST_TIMEOUT, 0, now_us);
            ctl_failsafe_stop(c, PDFS_END_HOST_TIMEOUT, now_us);
        }
    }

    /* loop-stall guard (ArduPilot style, from the 1 kHz timer): a main loop that stopped
     * polling cannot see the host or send telemetry; bring the fish to rest. The watchdog
     * resets the board later if the loop never comes back. */
    if (c->ms_since_poll < 0xFFFFFFFFu) {
        c->ms_since_poll++;
    }
    if (c->ms_since_poll >= PDFS_LOOP_STALL_MS && !c->stall_stopped) {
        c->stall_stopped = true;
        ctl_failsafe_stop(c, PDFS_END_HOST_TIMEOUT, now_us);
    }
}

void pdfs_ctl_servo_frame(pdfs_ctl_t *c, uint16_t pulse_us[3])
{
    float theta[3];
    pdfs_cpg_angles(&c->cpg, theta);
    pdfs_servo_update(&c->cal, theta, &c->servo);
    if (c->servo.clamped) {
        c->clamped = true;
    }
    for (int j = 0; j < 3; j++) {
        pulse_us[j] = c->servo.pulse_us[j];
    }
}

uint16_t pdfs_ctl_flags(const pdfs_ctl_t *c)
{
    uint16_t f = 0;
    if (c->state == PDFS_STATE_TRIAL) {
        f |= PDFS_FLAG_TRIAL;
    }
    if (c->state == PDFS_STATE_TRIAL || c->state == PDFS_STATE_RAMP_DOWN) {
        if (c->mode == PDFS_MODE_HOST) {
            f |= PDFS_FLAG_MODE_HOST;
        } else if (c->mode == PDFS_MODE_ONBOARD) {
            f |= PDFS_FLAG_MODE_ONBOARD;
        }
    }
    if (c->stale) {
        f |= PDFS_FLAG_STALE_FIX;
    }
    if (c->host_timeout_flag) {
        f |= PDFS_FLAG_HOST_TIMEOUT;
    }
    if (c->imu.fault) {
        f |= PDFS_FLAG_IMU_FAULT;
    }
    if (c->pwr.fault) {
        f |= PDFS_FLAG_POWER_FAULT;
    }
    if (c->policy.source == PDFS_POLICY_SRC_FLASH) {
        f |= PDFS_FLAG_POLICY_FLASH;
    }
    if (c->clamped) {
        f |= PDFS_FLAG_CLAMPED;
    }
    if (c->state == PDFS_STATE_RAMP_DOWN) {
        f |= PDFS_FLAG_RAMP_DOWN;
    }
    if (c->reset_reason == HAL_RESET_WATCHDOG) {
        f |= PDFS_FLAG_WDT_RESET;
    }
    f |= (uint16_t)(((unsigned)c->last_end << PDFS_FLAG_END_SHIFT) & PDFS_FLAG_END_MASK);
    return f;
}

/* ---- main loop ---------------------------------------------------------------------- */

void pdfs_ctl_poll(pdfs_ctl_t *c, uint32_t now_us)
{
    (void)now_us;
    c->ms_since_poll = 0;
    c->stall_stopped = false;
}
