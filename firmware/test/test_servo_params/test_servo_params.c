/*
 * Servo layer (per-joint calibration, hard joint limit, pulse range) and the parameter
 * table (defaults, ranges, NaN, |us_per_deg| >= 5, min < max, integer rounding).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>

#include <cmocka.h>

#include "pdfs/params.h"
#include "pdfs/servo.h"

#define DEG 0.017453292519943295f

static void test_defaults_map_center_and_slope(void **state)
{
    (void)state;
    pdfs_params_t p;
    pdfs_params_defaults(&p);
    pdfs_servo_cal_t cal;
    pdfs_servo_cal_from_params(&cal, &p);
    pdfs_servo_out_t out;
    const float zero[3] = {0, 0, 0};
    pdfs_servo_update(&cal, zero, &out);
    for (int j = 0; j < 3; j++) {
        assert_int_equal(out.pulse_us[j], 1500);
    }
    assert_false(out.clamped);
    const float th[3] = {10.0f * DEG, -20.0f * DEG, 30.0f * DEG};
    pdfs_servo_update(&cal, th, &out);
    assert_int_equal(out.pulse_us[0], 1603); /* 1500 + 10.3 * 10 */
    assert_int_equal(out.pulse_us[1], 1294); /* 1500 - 206 */
    assert_int_equal(out.pulse_us[2], 1809); /* 1500 + 309 */
    assert_false(out.clamped);
}

static void test_joint_limit_and_pulse_clamp(void **state)
{
    (void)state;
    pdfs_params_t p;
    pdfs_params_defaults(&p);
    pdfs_servo_cal_t cal;
    pdfs_servo_cal_from_params(&cal, &p);
    pdfs_servo_out_t out;
    const float th[3] = {60.0f * DEG, -50.0f * DEG, NAN};
    pdfs_servo_update(&cal, th, &out);
    assert_true(out.clamped);
    assert_true(fabsf(out.angle_rad[0] - 45.0f * DEG) < 1e-6f);
    assert_true(fabsf(out.angle_rad[1] + 45.0f * DEG) < 1e-6f);
    assert_true(fabsf(out.angle_rad[2] + 45.0f * DEG) < 1e-6f); /* NaN goes to a limit */
    assert_int_equal(out.pulse_us[0], 1964); /* 1500 + 463.5 */
    /* a tighter pulse range wins over the angle */
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_MAX_US0, 1700.0f), 0);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_MIN_US0 + 1, 1400.0f), 0);
    pdfs_servo_cal_from_params(&cal, &p);
    const float th2[3] = {30.0f * DEG, -30.0f * DEG, 0.0f};
    pdfs_servo_update(&cal, th2, &out);
    assert_int_equal(out.pulse_us[0], 1700);
    assert_int_equal(out.pulse_us[1], 1400);
    assert_int_equal(out.pulse_us[2], 1500);
    assert_true(out.clamped);
}

static void test_per_joint_calibration(void **state)
{
    (void)state;
    pdfs_params_t p;
    pdfs_params_defaults(&p);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_CENTER_US0 + 2, 1450.0f), 0);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_US_PER_DEG0 + 2, -11.1f), 0); /* mirrored */
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_JOINT_LIMIT_DEG, 20.0f), 0);
    pdfs_servo_cal_t cal;
    pdfs_servo_cal_from_params(&cal, &p);
    pdfs_servo_out_t out;
    const float th[3] = {10.0f * DEG, 25.0f * DEG, 10.0f * DEG};
    pdfs_servo_update(&cal, th, &out);
    assert_int_equal(out.pulse_us[0], 1603);
    assert_int_equal(out.pulse_us[1], 1706); /* limited to 20 deg */
    assert_int_equal(out.pulse_us[2], 1339); /* 1450 - 111 */
    assert_true(out.clamped);
}

static void test_param_ranges(void **state)
{
    (void)state;
    pdfs_params_t p;
    pdfs_params_defaults(&p);
    float v, lo, hi;
    assert_int_equal(pdfs_params_get(&p, PDFS_PARAM_SERVO_RATE_HZ, &v), 0);
    assert_true(v == 200.0f);
    assert_int_equal(pdfs_params_get(&p, PDFS_PARAM_HOST_TIMEOUT_MS, &v), 0);
    assert_true(v == 1000.0f);
    assert_int_equal(pdfs_params_range(PDFS_PARAM_CPG_GAIN, &lo, &hi), 0);
    assert_true(lo == 5.0f && hi == 50.0f);
    assert_int_equal(pdfs_params_get(&p, 0, &v), PDFS_E_UNKNOWN_PARAM);
    assert_int_equal(pdfs_params_get(&p, 20, &v), PDFS_E_UNKNOWN_PARAM);
    assert_int_equal(pdfs_params_set(&p, 99, 1.0f), PDFS_E_UNKNOWN_PARAM);

    const pdfs_params_t before = p;
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_RATE_HZ, 49.0f), PDFS_E_RANGE);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_RATE_HZ, 334.0f), PDFS_E_RANGE);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_RATE_HZ, NAN), PDFS_E_RANGE);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_RATE_HZ, INFINITY), PDFS_E_RANGE);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_US_PER_DEG0, 4.9f), PDFS_E_RANGE);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_US_PER_DEG0, -4.0f), PDFS_E_RANGE);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_MIN_US0, 2000.0f), PDFS_E_RANGE); /* = max */
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_MAX_US0 + 2, 900.0f), PDFS_E_RANGE); /* < min */
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_JOINT_LIMIT_DEG, 61.0f), PDFS_E_RANGE);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_CPG_COUPLING, -0.1f), PDFS_E_RANGE);
    assert_memory_equal(&p, &before, sizeof p); /* nothing changed */

    /* integers are rounded; the value in force is reported back */
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_RATE_HZ, 332.6f), 0);
    assert_int_equal(pdfs_params_get(&p, PDFS_PARAM_SERVO_RATE_HZ, &v), 0);
    assert_true(v == 333.0f);
    assert_int_equal(pdfs_params_set(&p, PDFS_PARAM_SERVO_US_PER_DEG0, -10.25f), 0);
    assert_int_equal(pdfs_params_get(&p, PDFS_PARAM_SERVO_US_PER_DEG0, &v), 0);
    assert_true(v == -10.25f);
    /* every id 1..19 has a range with min <= default <= max */
    pdfs_params_t d;
    pdfs_params_defaults(&d);
    for (int id = 1; id <= PDFS_PARAM_COUNT; id++) {
        assert_int_equal(pdfs_params_range(id, &lo, &hi), 0);
        assert_true(lo <= d.value[id] && d.value[id] <= hi);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_defaults_map_center_and_slope),
        cmocka_unit_test(test_joint_limit_and_pulse_clamp),
        cmocka_unit_test(test_per_joint_calibration),
        cmocka_unit_test(test_param_ranges),
    };
    return cmocka_run_group_tests_name("servo_params", tests, NULL, NULL);
}
