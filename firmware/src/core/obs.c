/* obs_v1 on the board (docs/contracts.md section 5); see pdfs/obs.h. */
#include "pdfs/obs.h"

#include <math.h>
#include <string.h>

void pdfs_obs_init(pdfs_obs_t *o)
{
    memset(o, 0, sizeof *o);
}

void pdfs_obs_start(pdfs_obs_t *o, float target_x, float target_y, float horizon_s,
                    uint32_t now_us)
{
    o->target_x = target_x;
    o->target_y = target_y;
    o->horizon_s = horizon_s;
    o->t_start_us = now_us;
    o->t_dec_us = now_us;
    o->started = false;
    o->has_prev = false;
    o->sum_gz = o->sum_p = 0.0f;
    o->n_gz = o->n_p = 0;
    o->a_prev[0] = o->a_prev[1] = o->a_prev[2] = 0.0f;
}

void pdfs_obs_fix(pdfs_obs_t *o, float x, float y, float yaw, uint32_t valid_us)
{
    o->fix.x = x;
    o->fix.y = y;
    o->fix.yaw = yaw;
    o->fix.t_us = valid_us;
    o->fix.id++;
    o->has_fix = true;
}

void pdfs_obs_sample(pdfs_obs_t *o, bool has_imu, float gyro_z_rad_s, bool has_power,
                     float power_w)
{
    if (has_imu) {
        o->sum_gz += gyro_z_rad_s;
        o->n_gz++;
    }
    if (has_power) {
        o->sum_p += power_w;
        o->n_p++;
    }
}

static float us_to_s(uint32_t dt_us)
{
    return (float)dt_us * 1e-6f;
}

float pdfs_obs_fix_age(const pdfs_obs_t *o, uint32_t now_us)
{
    if (!o->has_fix) {
        return PDFS_OBS_FIX_AGE_MAX_S;
    }
    const int32_t dt = (int32_t)(now_us - o->fix.t_us);
    const float age = dt > 0 ? us_to_s((uint32_t)dt) : 0.0f;
    return age < PDFS_OBS_FIX_AGE_MAX_S ? age : PDFS_OBS_FIX_AGE_MAX_S;
}

void pdfs_obs_compute(const pdfs_obs_t *o, uint32_t now_us, float out[PDFS_OBS_N])
{
    for (int i = 0; i < PDFS_OBS_N; i++) {
        out[i] = 0.0f;
    }
    if (o->has_fix) {
        const float c = cosf(o->fix.yaw), s = sinf(o->fix.yaw);
        const float dx = o->target_x - o->fix.x, dy = o->target_y - o->fix.y;
        out[PDFS_OBS_TGT_FWD] = dx * c + dy * s;
        out[PDFS_OBS_TGT_LAT] = -dx * s + dy * c;
        if (o->started && o->has_prev && o->prev.id != o->fix.id) {
            const int32_t dt_us = (int32_t)(o->fix.t_us - o->prev.t_us);
            if (dt_us > 0) {
                const float dt = us_to_s((uint32_t)dt_us);
                const float vx = (o->fix.x - o->prev.x) / dt, vy = (o->fix.y - o->prev.y) / dt;
                out[PDFS_OBS_U_CYC] = vx * c + vy * s;
                out[PDFS_OBS_V_CYC] = -vx * s + vy * c;
            }
        }
    }
    if (o->started) {
        if (o->n_gz > 0u) {
            out[PDFS_OBS_R_CYC] = o->sum_gz / (float)o->n_gz;
        }
        if (o->n_p > 0u) {
            out[PDFS_OBS_P_CYC] = o->sum_p / (float)o->n_p;
        }
        out[PDFS_OBS_T_CYC] = us_to_s(now_us - o->t_dec_us);
    }
    const float left = o->horizon_s - us_to_s(now_us - o->t_start_us);
    out[PDFS_OBS_T_LEFT] = left > 0.0f ? left : 0.0f;
    for (int i = 0; i < 3; i++) {
        out[PDFS_OBS_A_PREV0 + i] = o->a_prev[i];
    }
    out[PDFS_OBS_FIX_AGE] = pdfs_obs_fix_age(o, now_us);
}

void pdfs_obs_decided(pdfs_obs_t *o, uint32_t now_us, const float action[3])
{
    o->started = true;
    o->t_dec_us = now_us;
    o->has_prev = o->has_fix;
    o->prev = o->fix;
    o->sum_gz = o->sum_p = 0.0f;
    o->n_gz = o->n_p = 0;
    for (int i = 0; i < 3; i++) {
        o->a_prev[i] = action[i];
    }
}
