/*
 * obs_v1 on the board (docs/contracts.md section 5): each feature against its formula.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>

#include <cmocka.h>

#include "pdfs/obs.h"

#define M_PI_2 1.57079632679489661923

#define NEAR(a, b, tol) assert_true(fabs((double)(a) - (double)(b)) <= (tol))

static void test_trial_start_features(void **state)
{
    (void)state;
    pdfs_obs_t o;
    pdfs_obs_init(&o);
    float x[PDFS_OBS_N];
    /* no fix yet: fix_age 2, target features 0 */
    pdfs_obs_start(&o, 1.5f, -0.5f, 30.0f, 1000000u);
    pdfs_obs_sample(&o, true, 0.3f, true, 4.0f); /* accumulated before any cycle: unused */
    pdfs_obs_compute(&o, 1000000u, x);
    NEAR(x[PDFS_OBS_FIX_AGE], 2.0, 0);
    NEAR(x[PDFS_OBS_TGT_FWD], 0.0, 0);
    NEAR(x[PDFS_OBS_T_LEFT], 30.0, 1e-6);
    for (int i = 2; i <= 4; i++) {
        NEAR(x[i], 0.0, 0);
    }
    NEAR(x[PDFS_OBS_P_CYC], 0.0, 0);
    NEAR(x[PDFS_OBS_T_CYC], 0.0, 0);
    for (int i = 7; i <= 9; i++) {
        NEAR(x[i], 0.0, 0);
    }
}

static void test_target_in_body_frame(void **state)
{
    (void)state;
    pdfs_obs_t o;
    pdfs_obs_init(&o);
    pdfs_obs_fix(&o, 1.0f, 2.0f, (float)(M_PI_2), 500000u); /* facing +y */
    pdfs_obs_start(&o, 1.0f, 3.0f, 10.0f, 600000u);
    float x[PDFS_OBS_N];
    pdfs_obs_compute(&o, 600000u, x);
    NEAR(x[PDFS_OBS_TGT_FWD], 1.0, 1e-6); /* target 1 m ahead */
    NEAR(x[PDFS_OBS_TGT_LAT], 0.0, 1e-6);
    NEAR(x[PDFS_OBS_FIX_AGE], 0.1, 1e-6);
    pdfs_obs_fix(&o, 1.0f, 2.0f, 0.0f, 600000u); /* facing +x: target 1 m to the left */
    pdfs_obs_compute(&o, 600000u, x);
    NEAR(x[PDFS_OBS_TGT_FWD], 0.0, 1e-6);
    NEAR(x[PDFS_OBS_TGT_LAT], 1.0, 1e-6);
    /* fix age is capped at 2 s */
    pdfs_obs_compute(&o, 600000u + 5000000u, x);
    NEAR(x[PDFS_OBS_FIX_AGE], 2.0, 0);
}

static void test_cycle_features(void **state)
{
    (void)state;
    pdfs_obs_t o;
    pdfs_obs_init(&o);
    const uint32_t t0 = 4294000000u; /* the board clock wraps inside this trial */
    pdfs_obs_fix(&o, 0.0f, 0.0f, 0.0f, t0);
    pdfs_obs_start(&o, 2.0f, 0.0f, 20.0f, t0);
    const float a0[3] = {0.0f, 0.0f, 0.0f};
    pdfs_obs_decided(&o, t0, a0);
    /* during the cycle: samples, and a new fix 0.4 s later, moved 0.1 m along yaw 0.5 */
    const float yaw = 0.5f;
    pdfs_obs_sample(&o, true, 0.2f, true, 3.0f);
    pdfs_obs_sample(&o, true, 0.4f, false, 99.0f); /* power failed for this sample */
    pdfs_obs_sample(&o, false, 99.0f, true, 5.0f);
    pdfs_obs_fix(&o, 0.1f * cosf(yaw), 0.1f * sinf(yaw), yaw, t0 + 400000u);
    const uint32_t t1 = t0 + 500000u;
    float x[PDFS_OBS_N];
    pdfs_obs_compute(&o, t1, x);
    NEAR(x[PDFS_OBS_U_CYC], 0.25, 1e-5); /* 0.1 m / 0.4 s, forward */
    NEAR(x[PDFS_OBS_V_CYC], 0.0, 1e-5);
    NEAR(x[PDFS_OBS_R_CYC], 0.3, 1e-6);  /* mean of the good gyro samples */
    NEAR(x[PDFS_OBS_P_CYC], 4.0, 1e-6);  /* mean of the good power samples */
    NEAR(x[PDFS_OBS_T_CYC], 0.5, 1e-6);
    NEAR(x[PDFS_OBS_T_LEFT], 19.5, 1e-5);
    NEAR(x[PDFS_OBS_FIX_AGE], 0.1, 1e-6);
    const float a1[3] = {0.5f, -0.25f, 1.0f};
    pdfs_obs_decided(&o, t1, a1);
    /* next decision without a new fix: velocity 0; previous action reported */
    pdfs_obs_compute(&o, t1 + 300000u, x);
    NEAR(x[PDFS_OBS_U_CYC], 0.0, 0);
    NEAR(x[PDFS_OBS_V_CYC], 0.0, 0);
    NEAR(x[PDFS_OBS_R_CYC], 0.0, 0); /* accumulators were reset */
    NEAR(x[PDFS_OBS_A_PREV0], 0.5, 0);
    NEAR(x[PDFS_OBS_A_PREV0 + 1], -0.25, 0);
    NEAR(x[PDFS_OBS_A_PREV0 + 2], 1.0, 0);
    NEAR(x[PDFS_OBS_T_CYC], 0.3, 1e-6);
    /* t_left never negative */
    pdfs_obs_compute(&o, t0 + 30000000u, x);
    NEAR(x[PDFS_OBS_T_LEFT], 0.0, 0);
}

static void test_lateral_velocity(void **state)
{
    (void)state;
    pdfs_obs_t o;
    pdfs_obs_init(&o);
    pdfs_obs_fix(&o, 0.0f, 0.0f, 0.0f, 0u);
    pdfs_obs_start(&o, 0.0f, 0.0f, 10.0f, 0u);
    const float a[3] = {0};
    pdfs_obs_decided(&o, 0u, a);
    pdfs_obs_fix(&o, 0.0f, 0.05f, 0.0f, 250000u); /* sideways to the left */
    float x[PDFS_OBS_N];
    pdfs_obs_compute(&o, 300000u, x);
    NEAR(x[PDFS_OBS_U_CYC], 0.0, 1e-6);
    NEAR(x[PDFS_OBS_V_CYC], 0.2, 1e-5);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_trial_start_features),
        cmocka_unit_test(test_target_in_body_frame),
        cmocka_unit_test(test_cycle_features),
        cmocka_unit_test(test_lateral_velocity),
    };
    return cmocka_run_group_tests_name("obs", tests, NULL, NULL);
}
