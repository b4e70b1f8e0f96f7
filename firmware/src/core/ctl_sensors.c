/* Sensor start-up, the 100 Hz sample (telemetry snapshot, obs accumulators), sensor health
 * and its failsafe (control_internal.h). */
#include "hal/hal.h"
#include "control_internal.h"

void ctl_sensor_init_imu(pdfs_ctl_t *c)
{
    const int rc = pdfs_mpu6050_init(&c->imu.dev, PDFS_MPU6050_ADDR);
    c->imu.fault = rc != 0;
    c->imu.fails = rc != 0 ? PDFS_SENSOR_FAULT_AFTER : 0;
    c->imu.retry_in = PDFS_SENSOR_RETRY_SAMPLES;
}

void ctl_sensor_init_pwr(pdfs_ctl_t *c)
{
    const int rc = pdfs_ina219_init(&c->pwr.pdev, PDFS_INA219_ADDR);
    c->pwr.fault = rc != 0;
    c->pwr.fails = rc != 0 ? PDFS_SENSOR_FAULT_AFTER : 0;
    c->pwr.retry_in = PDFS_SENSOR_RETRY_SAMPLES;
}

/* one sensor's result this sample; returns true on a fault transition into fault */
static bool health_update(pdfs_ctl_sensor_health_t *h, int rc)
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

static int sample_imu(pdfs_ctl_t *c, pdfs_mpu6050_raw_t *raw)
{
    pdfs_ctl_sensor_health_t *h = &c->imu;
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

static int sample_pwr(pdfs_ctl_t *c, pdfs_ina219_raw_t *raw)
{
    pdfs_ctl_sensor_health_t *h = &c->pwr;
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
    pdfs_mpu6050_raw_t imu = {0};
    pdfs_ina219_raw_t pwr = {0};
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
        ctl_failsafe_stop(c, PDFS_END_IMU_FAULT, now_us);
    }
    if (rc_pwr != PDFS_E_SENSOR && health_update(&c->pwr, rc_pwr)) {
        pdfs_ctl_event(c, PDFS_EVT_SENSOR_FAULT, 1, now_us);
        ctl_failsafe_stop(c, PDFS_END_POWER_FAULT, now_us);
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
    if (!ctl_ring_push_slot(&c->smp_idx, PDFS_SAMPLE_QUEUE, &slot)) {
        c->samples_lost++; /* the main loop is late: counted as dropped when it returns */
        return;
    }
    pdfs_msg_telemetry_t *t = &c->samples[slot];
    t->t_us = now_us;
    t->tel_seq = seq;
    for (int i = 0; i < 3; i++) {
        t->accel[i] = c->imu_last.accel[i];
        t->gyro[i] = c->imu_last.gyro[i];
        t->setpoint_cdeg[i] = (int16_t)ctl_round_sat(c->servo.angle_rad[i] * RAD2DEG * 100.0f,
                                                 -32768, 32767);
        t->action[i] = (int8_t)ctl_round_sat(c->action[i] * 127.0f, -127, 127);
    }
    t->bus_mv = c->pwr_last.bus_mv;
    t->current_0p1ma = c->pwr_last.current_0p1ma;
    t->power_mw = c->pwr_last.power_mw;
    t->freq_mhz = (uint16_t)ctl_round_sat(c->cpg.nu * 1000.0f, 0, 65535);
    t->amp_cdeg = (uint16_t)ctl_round_sat(c->cpg.r * RAD2DEG * 100.0f, 0, 65535);
    t->bias_cdeg = (int16_t)ctl_round_sat(c->cpg.b * RAD2DEG * 100.0f, -32768, 32767);
    t->state = c->state;
    t->flags = pdfs_ctl_flags(c);
    c->clamped = false;
    t->tel_dropped = 0;
    t->cycle = c->cycle;
    ctl_ring_commit(&c->smp_idx, PDFS_SAMPLE_QUEUE);
}
