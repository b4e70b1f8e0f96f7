/* Servo angle -> pulse with per-joint calibration and hard limits; see pdfs/servo.h. */
#include "pdfs/servo.h"

#define RAD2DEG 57.2957795131f
#define DEG2RAD 0.0174532925199f

void pdfs_servo_cal_from_params(pdfs_servo_cal_t *cal, const pdfs_params_t *p)
{
    for (int j = 0; j < PDFS_SERVO_JOINTS; j++) {
        cal->center_us[j] = pdfs_params_value(p, PDFS_PARAM_SERVO_CENTER_US0 + j);
        cal->us_per_deg[j] = pdfs_params_value(p, PDFS_PARAM_SERVO_US_PER_DEG0 + j);
        cal->min_us[j] = pdfs_params_value(p, PDFS_PARAM_SERVO_MIN_US0 + j);
        cal->max_us[j] = pdfs_params_value(p, PDFS_PARAM_SERVO_MAX_US0 + j);
    }
    cal->joint_limit_rad = pdfs_params_value(p, PDFS_PARAM_JOINT_LIMIT_DEG) * DEG2RAD;
}

void pdfs_servo_update(const pdfs_servo_cal_t *cal, const float theta[PDFS_SERVO_JOINTS],
                       pdfs_servo_out_t *out)
{
    bool clamped = false;
    const float lim = cal->joint_limit_rad;
    for (int j = 0; j < PDFS_SERVO_JOINTS; j++) {
        float a = theta[j];
        if (!(a >= -lim)) { /* also NaN: go to the limit rather than anywhere */
            a = -lim;
            clamped = true;
        } else if (a > lim) {
            a = lim;
            clamped = true;
        }
        out->angle_rad[j] = a;
        float us = cal->center_us[j] + cal->us_per_deg[j] * (a * RAD2DEG);
        if (us < cal->min_us[j]) {
            us = cal->min_us[j];
            clamped = true;
        } else if (us > cal->max_us[j]) {
            us = cal->max_us[j];
            clamped = true;
        }
        out->pulse_us[j] = (uint16_t)(us + 0.5f);
    }
    out->clamped = clamped;
}
