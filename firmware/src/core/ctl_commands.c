/* The host commands' effects on the control core (SET_GAIT .. PARAM_SET) and INFO's fields
 * (control_internal.h; the framing and the replies are commands.c's). */
#include <string.h>

#include "hal/hal.h"
#include "pdfs/version.h"
#include "control_internal.h"

void pdfs_ctl_host_seen(pdfs_ctl_t *c, uint32_t now_us)
{
    c->t_host_rx_us = now_us;
    c->host_timeout_flag = false; /* the flag says the host is silent now (protocol.md) */
}

int pdfs_ctl_set_gait(pdfs_ctl_t *c, const pdfs_msg_gait_t *m, uint16_t *detail)
{
    const int rc = ctl_check_gait(m, detail, 0);
    if (rc != 0) {
        return rc;
    }
    if (c->state == PDFS_STATE_TRIAL && c->mode != PDFS_MODE_OPEN_LOOP) {
        return PDFS_E_STATE; /* the policy (onboard) or SET_ACTION (host) drives the gait */
    }
    pdfs_gait_t g;
    ctl_gait_from_msg(m, &g);
    const uint32_t irq = hal_irq_save();
    if (c->state == PDFS_STATE_TRIAL) {
        c->open_loop_gait = g; /* reported as the action from the next decision on */
    }
    c->clamped |= pdfs_cpg_queue(&c->cpg, g);
    hal_irq_restore(irq);
    return 0;
}

int pdfs_ctl_set_action(pdfs_ctl_t *c, const pdfs_msg_set_action_t *m, uint32_t now_us,
                        uint16_t *detail)
{
    for (uint16_t i = 0; i < 3; i++) {
        if (m->action[i] < -10000 || m->action[i] > 10000) {
            *detail = i;
            return PDFS_E_RANGE;
        }
    }
    if (c->state != PDFS_STATE_TRIAL || c->mode != PDFS_MODE_HOST) {
        return PDFS_E_STATE;
    }
    if (c->stale) {
        return PDFS_E_FIX_STALE; /* the last decision held the action: it stays in force */
    }
    float a[3];
    for (int i = 0; i < 3; i++) {
        a[i] = (float)m->action[i] * 1e-4f;
    }
    pdfs_gait_t g;
    pdfs_ctl_action_to_gait(a, &g);
    const uint32_t window_us =
        (uint32_t)pdfs_params_value(&c->params, PDFS_PARAM_HOST_ACTION_WINDOW_MS) * 1000u;
    const uint32_t irq = hal_irq_save();
    if (!c->host_acted && (uint32_t)(now_us - c->t_wrap_us) <= window_us) {
        c->clamped |= pdfs_cpg_apply(&c->cpg, g);
        memcpy(c->action, a, sizeof c->action);
        memcpy(c->obs.a_prev, a, sizeof c->obs.a_prev); /* the decision of this cycle */
        c->host_acted = true;
        c->host_pending = false;
    } else if (pdfs_cpg_at_rest(&c->cpg)) {
        c->clamped |= pdfs_cpg_queue(&c->cpg, g); /* at rest: applies at once */
        memcpy(c->action, a, sizeof c->action);
        c->host_pending = false;
    } else {
        c->clamped |= pdfs_cpg_queue(&c->cpg, g); /* late: at the next wrap */
        memcpy(c->host_pending_action, a, sizeof a);
        c->host_pending = true;
    }
    hal_irq_restore(irq);
    return 0;
}

int pdfs_ctl_start_trial(pdfs_ctl_t *c, const pdfs_msg_start_trial_t *m, uint32_t now_us,
                         uint16_t *detail)
{
    if (m->mode > PDFS_MODE_ONBOARD) {
        *detail = 0;
        return PDFS_E_RANGE;
    }
    if (m->flags != 0u) {
        *detail = 1;
        return PDFS_E_RANGE;
    }
    if (m->horizon_ms < PDFS_HORIZON_MS_MIN || m->horizon_ms > PDFS_HORIZON_MS_MAX) {
        *detail = 4;
        return PDFS_E_RANGE;
    }
    if (m->mode == PDFS_MODE_OPEN_LOOP) {
        const int rc = ctl_check_gait(&m->gait, detail, 5);
        if (rc != 0) {
            return rc;
        }
    }
    if (c->state == PDFS_STATE_TRIAL) {
        return PDFS_E_STATE;
    }
    if (c->imu.fault || c->pwr.fault) {
        return PDFS_E_SENSOR;
    }
    if (m->mode == PDFS_MODE_ONBOARD && !c->policy.has_active) {
        return PDFS_E_STATE;
    }
    const uint32_t irq = hal_irq_save();
    c->mode = m->mode;
    c->state = PDFS_STATE_TRIAL;
    c->t_start_us = now_us;
    c->horizon_us = m->horizon_ms * 1000u;
    c->cycle = 0;
    c->host_timeout_flag = false;
    c->last_end = 0;
    c->host_acted = false;
    c->host_pending = false;
    c->stale = false;
    c->t_host_rx_us = now_us;
    memset(c->action, 0, sizeof c->action);
    ctl_gait_from_msg(&m->gait, &c->open_loop_gait);
    pdfs_obs_start(&c->obs, (float)m->target_x_mm / 1000.0f, (float)m->target_y_mm / 1000.0f,
                   (float)m->horizon_ms / 1000.0f, now_us);
    pdfs_ctl_event(c, PDFS_EVT_TRIAL_STARTED, m->mode, now_us);
    ctl_decide(c, now_us, true);
    hal_irq_restore(irq);
    return 0;
}

void pdfs_ctl_stop(pdfs_ctl_t *c, uint32_t now_us)
{
    const uint32_t irq = hal_irq_save();
    if (c->state == PDFS_STATE_TRIAL) {
        ctl_end_trial(c, PDFS_END_STOP, now_us);
    } else {
        pdfs_cpg_stop(&c->cpg); /* an idle gait from SET_GAIT stops too */
    }
    hal_irq_restore(irq);
}

void pdfs_ctl_pos_fix(pdfs_ctl_t *c, const pdfs_msg_pos_fix_t *m, uint32_t now_us)
{
    const float x = (float)m->x_0p1mm / 10000.0f;
    const float y = (float)m->y_0p1mm / 10000.0f;
    const float yaw = (float)m->yaw_1e4rad / 10000.0f;
    const uint32_t valid_us = now_us - (uint32_t)m->age_ms * 1000u;
    const uint32_t irq = hal_irq_save();
    pdfs_obs_fix(&c->obs, x, y, yaw, valid_us);
    hal_irq_restore(irq);
}

int pdfs_ctl_param_set(pdfs_ctl_t *c, uint16_t id, float value)
{
    /* the id and the value are checked first (E_UNKNOWN_PARAM, E_RANGE), the state after */
    pdfs_params_t next = c->params;
    const int rc = pdfs_params_set(&next, id, value);
    if (rc != 0) {
        return rc;
    }
    if (c->state == PDFS_STATE_TRIAL) {
        return PDFS_E_STATE;
    }
    if (id == PDFS_PARAM_SERVO_RATE_HZ) {
        if (hal_pwm_set_rate((uint32_t)pdfs_params_value(&next, id)) != 0) {
            return PDFS_E_RANGE;
        }
    }
    const uint32_t irq = hal_irq_save();
    c->params = next;
    ctl_apply_params(c);
    hal_irq_restore(irq);
    return 0;
}

void pdfs_ctl_fill_info(const pdfs_ctl_t *c, pdfs_msg_info_t *m, uint32_t now_us)
{
    static const char build_id[] = PDFS_BUILD_ID PDFS_BUILD_SUFFIX;
    (void)now_us;
    memset(m, 0, sizeof *m);
    m->proto_version = PDFS_PROTO_VERSION;
    m->fw_major = PDFS_FW_MAJOR;
    m->fw_minor = PDFS_FW_MINOR;
    m->fw_patch = PDFS_FW_PATCH;
    m->reset_reason = c->reset_reason;
    m->state = c->state;
    memcpy(m->build_id, build_id, sizeof build_id < 16u ? sizeof build_id : 15u);
    memcpy(m->spec_id, PDFS_POLICY_SPEC_ID, sizeof PDFS_POLICY_SPEC_ID);
    if (c->policy.has_active) {
        memcpy(m->policy_hash, c->policy.active.hash, 8);
        m->policy_crc32 = c->policy.active.crc32;
        m->n_layers = (uint8_t)c->policy.active.n_layers;
        for (int i = 0; i < 4 && i <= c->policy.active.n_layers; i++) {
            m->dims[i] = c->policy.active.dims[i];
        }
    }
    m->policy_source = c->policy.source;
    m->baud = HAL_UART_BAUD;
    m->telemetry_hz = PDFS_TELEMETRY_HZ;
    m->accel_lsb_per_g = PDFS_MPU6050_ACCEL_LSB_PER_G;
    m->gyro_lsb_per_dps_x10 = PDFS_MPU6050_GYRO_LSB_PER_DPS_X10;
    m->uptime_ms = hal_time_ms();
    m->max_policy_bytes = (uint16_t)(PDFS_POLICY_MAX_BYTES > 0xFFFFu ? 0xFFFFu
                                                                     : PDFS_POLICY_MAX_BYTES);
}
