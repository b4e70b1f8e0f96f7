/*
 * Servo layer: hard joint limit, then angle -> pulse width per joint with calibration
 * (centre, us per degree, min/max pulse). Frame rate 50..333 Hz (the HAL's PWM period).
 */
#ifndef PDFS_SERVO_H
#define PDFS_SERVO_H

#include <stdbool.h>
#include <stdint.h>

#include "pdfs/params.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_SERVO_JOINTS 3

typedef struct {
    float center_us[PDFS_SERVO_JOINTS];
    float us_per_deg[PDFS_SERVO_JOINTS];
    float min_us[PDFS_SERVO_JOINTS];
    float max_us[PDFS_SERVO_JOINTS];
    float joint_limit_rad;
} pdfs_servo_cal_t;

/* Calibration from the parameter table (ids 2..14). */
void pdfs_servo_cal_from_params(pdfs_servo_cal_t *cal, const pdfs_params_t *p);

typedef struct {
    float angle_rad[PDFS_SERVO_JOINTS]; /* setpoints after the joint limit */
    uint16_t pulse_us[PDFS_SERVO_JOINTS];
    bool clamped; /* joint limit or pulse range hit by this update */
} pdfs_servo_out_t;

/* Joint limit (|theta| <= joint_limit_rad), then pulse = centre + us_per_deg * deg, clamped
 * to [min_us, max_us] and rounded to the nearest microsecond. */
void pdfs_servo_update(const pdfs_servo_cal_t *cal, const float theta[PDFS_SERVO_JOINTS],
                       pdfs_servo_out_t *out);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_SERVO_H */
