/* Device control core: trial state machine, decisions, sampling, failsafes; see
 * pdfs/control.h. */
#include "pdfs/control.h"

#include <math.h>
#include <string.h>

#include "hal/hal.h"
#include "pdfs/version.h"

#define DEG2RAD 0.0174532925199f
#define RAD2DEG 57.2957795131f
#define GYRO_RAD_PER_LSB (DEG2RAD / 65.5f) /* +-500 dps range */

/* ---- small helpers ------------------------------------------------------------------ */

static int32_t round_sat(float x, int32_t lo, int32_t hi)
{
    if (!(x >= (float)lo)) {
        return lo;
    }
    if (x >= (float)hi) {
        return hi;
    }
    return (int32_t)lroundf(x);
}

void pdfs_action_to_gait(const float a[3], pdfs_gait_t *g)
{
    g->freq_hz = 3.0f + 2.0f * a[0];
    g->amp_rad = (20.0f + 10.0f * a[1]) * DEG2RAD;
    g->bias_rad = (10.0f * a[2]) * DEG2RAD;
}

void pdfs_gait_to_action(const pdfs_gait_t *g, float a[3])
{
    a[0] = (g->freq_hz - 3.0f) * 0.5f;
    a[1] = (g->amp_rad * RAD2DEG - 20.0f) * 0.1f;
    a[2] = (g->bias_rad * RAD2DEG) * 0.1f;
}

/* the active policy's own action map (act_offset + act_gain * a), act_v1 without one */
static void policy_action_to_gait(const pdfs_ctl_t *c, const float a[3], pdfs_gait_t *g)
{
    const pdfs_policy_t *p = &c->policy.active;
    if (!c->policy.has_active || p->act_offset == NULL || p->act_gain == NULL) {
        pdfs_action_to_gait(a, g);
        return;
    }
    g->freq_hz = p->act_offset[0] + p->act_gain[0] * a[0];
    g->amp_rad = (p->act_offset[1] + p->act_gain[1] * a[1]) * DEG2RAD;
    g->bias_rad = (p->act_offset[2] + p->act_gain[2] * a[2]) * DEG2RAD;
}

static void gait_from_msg(const pdfs_msg_gait_t *m, pdfs_gait_t *g)
{
    g->freq_hz = (float)m->freq_mhz * 1e-3f;
    g->amp_rad = (float)m->amp_cdeg * 0.01f * DEG2RAD;
    g->bias_rad = (float)m->bias_cdeg * 0.01f * DEG2RAD;
}

static int check_gait(const pdfs_msg_gait_t *m, uint16_t *detail, uint16_t first_field)
{
    if (m->freq_mhz < PDFS_FREQ_MHZ_MIN || m->freq_mhz > PDFS_FREQ_MHZ_MAX) {
        *detail = first_field;
        return PDFS_E_RANGE;
    }
    if (m->amp_cdeg < PDFS_AMP_CDEG_MIN || m->amp_cdeg > PDFS_AMP_CDEG_MAX) {
        *detail = (uint16_t)(first_field + 1u);
        return PDFS_E_RANGE;
    }
    if (m->bias_cdeg < PDFS_BIAS_CDEG_MIN || m->bias_cdeg > PDFS_BIAS_CDEG_MAX) {
        *detail = (uint16_t)(first_field + 2u);
        return PDFS_E_RANGE;
    }
    return 0;
}

/* ring helpers: one producer context at a time (interrupt pushes run with interrupts
 * masked at their own priority; main-loop pushes take a critical section) */
static bool ring_push_slot(pdfs_ring_idx_t *r, uint8_t cap, uint8_t *slot)
{
    const uint8_t next = (uint8_t)((r->head + 1u) % cap);
    if (next == r->tail) {
        return false;
    }
    *slot = r->head;
    return true;
}

static void ring_commit(pdfs_ring_idx_t *r, uint8_t cap)
{
    r->head = (uint8_t)((r->head + 1u) % cap);
}

static bool ring_pop_slot(const pdfs_ring_idx_t *r, uint8_t *slot)
{
    if (r->tail == r->head) {
        return false;
    }
    *slot = r->tail;
    return true;
}

static void ring_release(pdfs_ring_idx_t *r, uint8_t cap)
{
    r->tail = (uint8_t)((r->tail + 1u) % cap);
}

void pdfs_ctl_event(pdfs_ctl_t *c, uint8_t code, int32_t value, uint32_t now_us)
{
    const uint32_t irq = hal_irq_save();
    uint8_t slot;
    if (ring_push_slot(&c->ev_idx, PDFS_EVENT_QUEUE, &slot)) {
        c->events[slot].t_us = now_us;
        c->events[slot].code = code;
        c->events[slot].value = value;
        ring_commit(&c->ev_idx, PDFS_EVENT_QUEUE);
    } else {
        c->events_lost++;
    }
    hal_irq_restore(irq);
}

/* ---- init --------------------------------------------------------------------------- */

static void sensor_init_imu(pdfs_ctl_t *c)
{
    const int rc = pdfs_mpu6050_init(&c->imu.dev, PDFS_MPU6050_ADDR);
    c->imu.fault = rc != 0;
    c->imu.fails = rc != 0 ? PDFS_SENSOR_FAULT_AFTER : 0;
    c->imu.retry_in = PDFS_SENSOR_RETRY_SAMPLES;
}

static void sensor_init_pwr(pdfs_ctl_t *c)
{
    const int rc = pdfs_ina219_init(&c->pwr.pdev, PDFS_INA219_ADDR);
    c->pwr.fault = rc != 0;
    c->pwr.fails = rc != 0 ? PDFS_SENSOR_FAULT_AFTER : 0;
    c->pwr.retry_in = PDFS_SENSOR_RETRY_SAMPLES;
}

static void apply_params(pdfs_ctl_t *c)
{
    pdfs_servo_cal_from_params(&c->cal, &c->params);
    const float a = pdfs_param(&c->params, PDFS_PARAM_CPG_GAIN);
    pdfs_cpg_set_gains(&c->cpg, a, 2.0f * a, pdfs_param(&c->params, PDFS_PARAM_CPG_COUPLING));
}

void pdfs_ctl_init(pdfs_ctl_t *c, uint8_t reset_reason, uint32_t now_us)
{
    memset(c, 0, sizeof *c);
    c->reset_reason = reset_reason;
    pdfs_params_defaults(&c->params);
    pdfs_cpg_init(&c->cpg, PDFS_CPG_GAIN_DEFAULT, PDFS_CPG_STOP_GAIN_DEFAULT,
                  PDFS_CPG_COUPLING_DEFAULT);
    apply_params(c);
    pdfs_obs_init(&c->obs);
    c->state = PDFS_STATE_IDLE;
    c->t_host_rx_us = now_us;
    sensor_init_imu(c);
    sensor_init_pwr(c);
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

static void end_trial(pdfs_ctl_t *c, int reason, uint32_t now_us)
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
static void failsafe_stop(pdfs_ctl_t *c, int reason, uint32_t now_us)
{
    if (c->state == PDFS_STATE_TRIAL) {
        end_trial(c, reason, now_us);
    } else {
        pdfs_cpg_stop(&c->cpg);
    }
}

static void push_cycle(pdfs_ctl_t *c, uint32_t now_us, uint8_t decided_by, const float *obs)
{
    uint8_t slot;
    if (!ring_push_slot(&c->cyc_idx, PDFS_CYCLE_QUEUE, &slot)) {
        c->cycles_lost++;
        return;
    }
    pdfs_msg_cycle_t *m = &c->cycles[slot];
    m->t_us = now_us;
    m->cycle = c->cycle;
    m->decided_by = decided_by;
    memcpy(m->obs, obs, sizeof m->obs);
    for (int i = 0; i < 3; i++) {
        m->action[i] = (int16_t)round_sat(c->action[i] * 10000.0f, -10000, 10000);
    }
    m->freq_mhz = (uint16_t)round_sat(c->cpg.tgt_nu * 1000.0f, 0, 65535);
    m->amp_cdeg = (uint16_t)round_sat(c->cpg.tgt_r * RAD2DEG * 100.0f, 0, 65535);
    m->bias_cdeg = (int16_t)round_sat(c->cpg.tgt_b * RAD2DEG * 100.0f, -32768, 32767);
    ring_commit(&c->cyc_idx, PDFS_CYCLE_QUEUE);
}

/* A decision point: trial start or a lead wrap (interrupt context, or main with
 * interrupts masked). */
static void decide(pdfs_ctl_t *c, uint32_t now_us, bool at_start)
{
    float obs[PDFS_OBS_N];
    pdfs_obs_compute(&c->obs, now_us, obs);
    const bool stale = obs[PDFS_OBS_FIX_AGE] * 1000.0f >
                       pdfs_param(&c->params, PDFS_PARAM_FIX_STALE_MS);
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
        policy_action_to_gait(c, c->action, &g);
        c->clamped |= pdfs_cpg_apply(&c->cpg, g);
        decided_by = PDFS_DECIDED_ONBOARD;
        break;
    case PDFS_MODE_HOST:
        if (stale) {
            /* hold the last action for this cycle, as onboard: a late action the CPG took
             * at this wrap is undone, SET_ACTION is refused (E_FIX_STALE) until a decision
             * with a fresh fix */
            if (c->host_pending) {
                pdfs_action_to_gait(c->action, &g);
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
        pdfs_gait_to_action(&c->open_loop_gait, c->action);
        decided_by = PDFS_DECIDED_OPEN_LOOP;
        break;
    }
    c->t_wrap_us = now_us;
    push_cycle(c, now_us, decided_by, obs);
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
            end_trial(c, PDFS_END_HORIZON, now_us);
        } else if ((uint32_t)(now_us - c->t_host_rx_us) >=
                   (uint32_t)pdfs_param(&c->params, PDFS_PARAM_HOST_TIMEOUT_MS) * 1000u) {
            c->host_timeout_flag = true;
            pdfs_ctl_event(c, PDFS_EVT_HOST_TIMEOUT, 0, now_us);
            end_trial(c, PDFS_END_HOST_TIMEOUT, now_us);
        } else if (wrapped) {
            c->cycle++;
            decide(c, now_us, false);
        }
    } else {
        if (c->state == PDFS_STATE_RAMP_DOWN && pdfs_cpg_at_rest(&c->cpg)) {
            c->state = (c->imu.fault || c->pwr.fault) ? PDFS_STATE_FAULT : PDFS_STATE_IDLE;
        }
        /* outside a trial too: a gait from SET_GAIT never swims unwatched (protocol.md,
         * Failsafes) */
        if (gait_commanded(c) &&
            (uint32_t)(now_us - c->t_host_rx_us) >=
                (uint32_t)pdfs_param(&c->params, PDFS_PARAM_HOST_TIMEOUT_MS) * 1000u) {
            c->host_timeout_flag = true;
            pdfs_ctl_event(c, PDFS_EVT_HOST_TIMEOUT, 0, now_us);
            failsafe_stop(c, PDFS_END_HOST_TIMEOUT, now_us);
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
        failsafe_stop(c, PDFS_END_HOST_TIMEOUT, now_us);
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

/* one sensor's result this sample; returns true on a fault transition into fault */
static bool health_update(pdfs_sensor_health_t *h, int rc)
{
    if (rc == 0) {
        h->fails = 0;
        h->fault = false;
        return false;
    }
    if (h->fails < 255u) {
        h->fails++;
    }
    if (!h->fault && h->fails >= PDFS_SENSOR_FAULT_AFTER) {
        h->fault = true;
        h->retry_in = PDFS_SENSOR_RETRY_SAMPLES;
        return true;
    }
    return false;
}

static int sample_imu(pdfs_ctl_t *c, pdfs_imu_raw_t *raw)
{
    pdfs_sensor_health_t *h = &c->imu;
    if (!h->dev.ready) {
        if (!h->fault || --h->retry_in == 0u) {
            h->retry_in = PDFS_SENSOR_RETRY_SAMPLES;
            const int rc = pdfs_mpu6050_init(&h->dev, PDFS_MPU6050_ADDR);
            if (rc != 0) {
                return rc;
            }
        } else {
            return PDFS_E_SENSOR; /* waiting for the next retry */
        }
    }
    const int rc = pdfs_mpu6050_read(&h->dev, raw);
    if (rc != 0 && h->fails + 1u >= PDFS_SENSOR_FAULT_AFTER) {
        h->dev.ready = 0; /* re-initialise when it answers again (it may have reset) */
    }
    return rc;
}

static int sample_pwr(pdfs_ctl_t *c, pdfs_power_raw_t *raw)
{
    pdfs_sensor_health_t *h = &c->pwr;
    if (!h->pdev.ready) {
        if (!h->fault || --h->retry_in == 0u) {
            h->retry_in = PDFS_SENSOR_RETRY_SAMPLES;
            const int rc = pdfs_ina219_init(&h->pdev, PDFS_INA219_ADDR);
            if (rc != 0) {
                return rc;
            }
        } else {
            return PDFS_E_SENSOR;
        }
    }
    const int rc = pdfs_ina219_read(&h->pdev, raw);
    if (rc != 0 && h->fails + 1u >= PDFS_SENSOR_FAULT_AFTER) {
        h->pdev.ready = 0;
    }
    return rc;
}

void pdfs_ctl_sample_100hz(pdfs_ctl_t *c, uint32_t now_us)
{
    pdfs_imu_raw_t imu = {0};
    pdfs_power_raw_t pwr = {0};
    const int rc_imu = sample_imu(c, &imu);
    const int rc_pwr = sample_pwr(c, &pwr);
    const bool was_faulted = c->imu.fault || c->pwr.fault;
    if (rc_imu == 0) {
        c->imu_last = imu;
    }
    if (rc_pwr == 0) {
        c->pwr_last = pwr;
    }
    /* the sampling interrupt has the lowest priority: what the 1 kHz tick also touches
     * (trial state, CPG targets, obs accumulators) is changed with interrupts masked */
    uint32_t irq = hal_irq_save();
    if (rc_imu != PDFS_E_SENSOR && health_update(&c->imu, rc_imu)) {
        pdfs_ctl_event(c, PDFS_EVT_SENSOR_FAULT, 0, now_us);
        failsafe_stop(c, PDFS_END_IMU_FAULT, now_us);
    }
    if (rc_pwr != PDFS_E_SENSOR && health_update(&c->pwr, rc_pwr)) {
        pdfs_ctl_event(c, PDFS_EVT_SENSOR_FAULT, 1, now_us);
        failsafe_stop(c, PDFS_END_POWER_FAULT, now_us);
    }
    const bool faulted = c->imu.fault || c->pwr.fault;
    if (c->state == PDFS_STATE_IDLE && faulted) {
        c->state = PDFS_STATE_FAULT;
    } else if (c->state == PDFS_STATE_FAULT && !faulted && was_faulted) {
        c->state = PDFS_STATE_IDLE;
    }
    pdfs_obs_sample(&c->obs, rc_imu == 0, (float)imu.gyro[2] * GYRO_RAD_PER_LSB, rc_pwr == 0,
                    (float)pwr.power_mw * 1e-3f);
    hal_irq_restore(irq);

    /* the telemetry sample: everything at this instant; tel_dropped is filled when sent */
    const uint32_t seq = c->tel_seq++;
    uint8_t slot;
    if (!ring_push_slot(&c->smp_idx, PDFS_SAMPLE_QUEUE, &slot)) {
        c->samples_lost++; /* the main loop is late: counted as dropped when it returns */
        return;
    }
    pdfs_msg_telemetry_t *t = &c->samples[slot];
    t->t_us = now_us;
    t->tel_seq = seq;
    for (int i = 0; i < 3; i++) {
        t->accel[i] = c->imu_last.accel[i];
        t->gyro[i] = c->imu_last.gyro[i];
        t->setpoint_cdeg[i] = (int16_t)round_sat(c->servo.angle_rad[i] * RAD2DEG * 100.0f,
                                                 -32768, 32767);
        t->action[i] = (int8_t)round_sat(c->action[i] * 127.0f, -127, 127);
    }
    t->bus_mv = c->pwr_last.bus_mv;
    t->current_0p1ma = c->pwr_last.current_0p1ma;
    t->power_mw = c->pwr_last.power_mw;
    t->freq_mhz = (uint16_t)round_sat(c->cpg.nu * 1000.0f, 0, 65535);
    t->amp_cdeg = (uint16_t)round_sat(c->cpg.r * RAD2DEG * 100.0f, 0, 65535);
    t->bias_cdeg = (int16_t)round_sat(c->cpg.b * RAD2DEG * 100.0f, -32768, 32767);
    t->state = c->state;
    t->flags = pdfs_ctl_flags(c);
    c->clamped = false;
    t->tel_dropped = 0;
    t->cycle = c->cycle;
    ring_commit(&c->smp_idx, PDFS_SAMPLE_QUEUE);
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

void pdfs_ctl_flush(pdfs_ctl_t *c, pdfs_link_t *link)
{
    uint8_t buf[PDFS_LEN_CYCLE];
    uint8_t slot;
    /* what the interrupts could not queue counts as dropped, by kind */
    const uint32_t irq = hal_irq_save();
    const uint32_t lost[3] = {c->events_lost, c->cycles_lost, c->samples_lost};
    c->events_lost = c->cycles_lost = c->samples_lost = 0;
    hal_irq_restore(irq);
    static const pdfs_tx_kind_t kinds[3] = {PDFS_TX_EVENT, PDFS_TX_CYCLE, PDFS_TX_TELEMETRY};
    for (unsigned k = 0; k < 3u; k++) {
        for (uint32_t i = 0; i < lost[k]; i++) {
            pdfs_link_count_drop(link, kinds[k]);
        }
    }
    while (ring_pop_slot(&c->ev_idx, &slot)) {
        const size_t n = pdfs_msg_encode_event(buf, &c->events[slot]);
        ring_release(&c->ev_idx, PDFS_EVENT_QUEUE);
        (void)pdfs_link_send(link, PDFS_MSG_EVENT, buf, n);
    }
    while (ring_pop_slot(&c->cyc_idx, &slot)) {
        const size_t n = pdfs_msg_encode_cycle(buf, &c->cycles[slot]);
        ring_release(&c->cyc_idx, PDFS_CYCLE_QUEUE);
        (void)pdfs_link_send(link, PDFS_MSG_CYCLE, buf, n);
    }
    while (ring_pop_slot(&c->smp_idx, &slot)) {
        pdfs_msg_telemetry_t t = c->samples[slot];
        ring_release(&c->smp_idx, PDFS_SAMPLE_QUEUE);
        t.tel_dropped = pdfs_link_dropped_u16(link, PDFS_TX_TELEMETRY);
        const size_t n = pdfs_msg_encode_telemetry(buf, &t);
        (void)pdfs_link_send(link, PDFS_MSG_TELEMETRY, buf, n);
    }
}

/* ---- commands ----------------------------------------------------------------------- */

void pdfs_ctl_host_seen(pdfs_ctl_t *c, uint32_t now_us)
{
    c->t_host_rx_us = now_us;
    c->host_timeout_flag = false; /* the flag says the host is silent now (protocol.md) */
}

int pdfs_ctl_set_gait(pdfs_ctl_t *c, const pdfs_msg_gait_t *m, uint16_t *detail)
{
    const int rc = check_gait(m, detail, 0);
    if (rc != 0) {
        return rc;
    }
    if (c->state == PDFS_STATE_TRIAL && c->mode != PDFS_MODE_OPEN_LOOP) {
        return PDFS_E_STATE; /* the policy (onboard) or SET_ACTION (host) drives the gait */
    }
    pdfs_gait_t g;
    gait_from_msg(m, &g);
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
    pdfs_action_to_gait(a, &g);
    const uint32_t window_us =
        (uint32_t)pdfs_param(&c->params, PDFS_PARAM_HOST_ACTION_WINDOW_MS) * 1000u;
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
        const int rc = check_gait(&m->gait, detail, 5);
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
    gait_from_msg(&m->gait, &c->open_loop_gait);
    pdfs_obs_start(&c->obs, (float)m->target_x_mm / 1000.0f, (float)m->target_y_mm / 1000.0f,
                   (float)m->horizon_ms / 1000.0f, now_us);
    pdfs_ctl_event(c, PDFS_EVT_TRIAL_STARTED, m->mode, now_us);
    decide(c, now_us, true);
    hal_irq_restore(irq);
    return 0;
}

void pdfs_ctl_stop(pdfs_ctl_t *c, uint32_t now_us)
{
    const uint32_t irq = hal_irq_save();
    if (c->state == PDFS_STATE_TRIAL) {
        end_trial(c, PDFS_END_STOP, now_us);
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
        if (hal_pwm_set_rate((uint32_t)pdfs_param(&next, id)) != 0) {
            return PDFS_E_RANGE;
        }
    }
    const uint32_t irq = hal_irq_save();
    c->params = next;
    apply_params(c);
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
