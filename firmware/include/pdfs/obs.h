/*
 * Observation obs_v1 on the board (docs/contracts.md section 5): twelve float32 features
 * computed at each decision point (trial start and each lead wrap). Pure computation: the
 * caller passes board times (microseconds, wrapping uint32) and sensor values.
 */
#ifndef PDFS_OBS_H
#define PDFS_OBS_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_OBS_N 12
enum {
    PDFS_OBS_TGT_FWD = 0,
    PDFS_OBS_TGT_LAT = 1,
    PDFS_OBS_U_CYC = 2,
    PDFS_OBS_V_CYC = 3,
    PDFS_OBS_R_CYC = 4,
    PDFS_OBS_T_LEFT = 5,
    PDFS_OBS_P_CYC = 6,
    PDFS_OBS_A_PREV0 = 7,
    PDFS_OBS_T_CYC = 10,
    PDFS_OBS_FIX_AGE = 11,
};
#define PDFS_OBS_FIX_AGE_MAX_S 2.0f

typedef struct {
    float x, y, yaw;  /* tank frame, m, rad */
    uint32_t t_us;    /* board time the pose was valid (receive time - known age) */
    uint32_t id;      /* increments for every fix received */
} pdfs_obs_fix_t;

typedef struct {
    float target_x, target_y; /* tank frame, m */
    uint32_t t_start_us;
    float horizon_s;
    bool started;       /* a decision has been made since the trial started */
    uint32_t t_dec_us;  /* time of the previous decision */
    bool has_fix, has_prev;
    pdfs_obs_fix_t fix, prev; /* latest fix; fix latest at the previous decision */
    float sum_gz, sum_p;  /* since the previous decision: gyro z (rad/s), power (W) */
    uint32_t n_gz, n_p;
    float a_prev[3];
} pdfs_obs_t;

/* Trial start: target and horizon; accumulators and previous action cleared. The latest
 * fix (if any) is kept: it came from the tracker before the start. */
void pdfs_obs_start(pdfs_obs_t *o, float target_x, float target_y, float horizon_s,
                    uint32_t now_us);
/* Power-on state: no fix, nothing accumulated. */
void pdfs_obs_init(pdfs_obs_t *o);
/* A position fix from POS_FIX; valid_us = board time at which the pose was valid. */
void pdfs_obs_fix(pdfs_obs_t *o, float x, float y, float yaw, uint32_t valid_us);
/* One 100 Hz sample; pass has_imu / has_power false for a sensor that failed. */
void pdfs_obs_sample(pdfs_obs_t *o, bool has_imu, float gyro_z_rad_s, bool has_power,
                     float power_w);
/* Fix age at now, seconds, capped at 2 (2 without a fix). */
float pdfs_obs_fix_age(const pdfs_obs_t *o, uint32_t now_us);
/* The twelve features at a decision at now. Does not change the state. */
void pdfs_obs_compute(const pdfs_obs_t *o, uint32_t now_us, float out[PDFS_OBS_N]);
/* After a decision: remember the fix, reset the accumulators, store the action in force. */
void pdfs_obs_decided(pdfs_obs_t *o, uint32_t now_us, const float action[3]);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_OBS_H */
