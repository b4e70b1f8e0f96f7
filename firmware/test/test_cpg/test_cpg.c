/*
 * CPG cpg_v1: phase lags between joints and smoothness measured numerically, cycle
 * locking, rest handling, stop ramp timing, limits, and the shared vectors
 * (spec/vectors/cpg_v1.json from the NumPy CPG, within 1e-4 rad).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <math.h>

#include <cmocka.h>

#include "pdfs/cpg.h"

#define DEG (3.14159265358979 / 180.0)
#define TWO_PI_D 6.283185307179586
#define M_PI 3.14159265358979323846

static pdfs_gait_t gait(double f, double a_deg, double b_deg)
{
    pdfs_gait_t g = {(float)f, (float)(a_deg * DEG), (float)(b_deg * DEG)};
    return g;
}

static void new_cpg(pdfs_cpg_t *c)
{
    pdfs_cpg_init(c, PDFS_CPG_GAIN_DEFAULT, PDFS_CPG_STOP_GAIN_DEFAULT, PDFS_CPG_COUPLING_DEFAULT);
}

static void run(pdfs_cpg_t *c, int steps)
{
    for (int i = 0; i < steps; i++) {
        (void)pdfs_cpg_step(c);
    }
}

/* phase of each joint relative to joint 0 from a DFT at the oscillation frequency over
 * whole cycles: returns lag_j = phase_0 - phase_j in (-pi, pi] */
static void measure_lags(pdfs_cpg_t *c, double f, double lag[3], double amp[3])
{
    const int n = (int)lround(4.0 / f * 1000.0); /* four whole cycles of 1 ms steps */
    double s[3] = {0}, co[3] = {0};
    for (int k = 0; k < n; k++) {
        (void)pdfs_cpg_step(c);
        float th[3];
        pdfs_cpg_angles(c, th);
        const double w = TWO_PI_D * f * (double)k * 1e-3;
        for (int j = 0; j < 3; j++) {
            s[j] += (th[j] - c->b) * sin(w);
            co[j] += (th[j] - c->b) * cos(w);
        }
    }
    const double ph0 = atan2(co[0], s[0]);
    for (int j = 0; j < 3; j++) {
        double d = ph0 - atan2(co[j], s[j]);
        while (d <= -M_PI) d += TWO_PI_D;
        while (d > M_PI) d -= TWO_PI_D;
        lag[j] = d;
        amp[j] = 2.0 * sqrt(s[j] * s[j] + co[j] * co[j]) / n;
    }
}

static void test_phase_lags_head_to_tail(void **state)
{
    (void)state;
    const double freqs[] = {1.0, 2.5, 5.0};
    for (size_t i = 0; i < 3; i++) {
        pdfs_cpg_t c;
        new_cpg(&c);
        (void)pdfs_cpg_queue(&c, gait(freqs[i], 20.0, 0.0));
        run(&c, 3000);
        double lag[3], amp[3];
        measure_lags(&c, freqs[i], lag, amp);
        /* each joint lags the one ahead of it by pi/3: the wave travels head to tail */
        assert_true(fabs(lag[1] - M_PI / 3.0) < 0.01);
        assert_true(fabs(lag[2] - 2.0 * M_PI / 3.0) < 0.01);
        for (int j = 0; j < 3; j++) {
            assert_true(fabs(amp[j] - 20.0 * DEG) < 0.005);
        }
    }
}

static void test_coupling_restores_lags(void **state)
{
    (void)state;
    pdfs_cpg_t c;
    new_cpg(&c);
    (void)pdfs_cpg_queue(&c, gait(2.0, 20.0, 0.0));
    run(&c, 1000);
    c.phi[1] += 1.0f; /* a disturbance of the phase of joints 1 and 2 */
    c.phi[2] -= 0.7f;
    run(&c, 4000);
    double lag[3], amp[3];
    measure_lags(&c, 2.0, lag, amp);
    assert_true(fabs(lag[1] - M_PI / 3.0) < 0.01);
    assert_true(fabs(lag[2] - 2.0 * M_PI / 3.0) < 0.01);
}

/* angle and angular velocity never step: over gait changes and a stop, the largest
 * per-step change of velocity stays of the order of the steady oscillation's */
static void test_smooth_through_changes(void **state)
{
    (void)state;
    pdfs_cpg_t c;
    new_cpg(&c);
    (void)pdfs_cpg_queue(&c, gait(2.0, 20.0, 0.0));
    run(&c, 2000);
    const pdfs_gait_t seq[] = {gait(5.0, 30.0, 10.0), gait(1.0, 10.0, -10.0), gait(4.0, 25.0, 5.0)};
    float prev[3], prev_v[3] = {0};
    pdfs_cpg_angles(&c, prev);
    double max_dv = 0.0, max_dth = 0.0;
    const double dt = 1e-3;
    for (int phase = 0; phase < 4; phase++) {
        if (phase < 3) {
            (void)pdfs_cpg_apply(&c, seq[phase]);
        } else {
            pdfs_cpg_stop(&c);
        }
        for (int k = 0; k < 1500; k++) {
            (void)pdfs_cpg_step(&c);
            float th[3];
            pdfs_cpg_angles(&c, th);
            for (int j = 0; j < 3; j++) {
                const double v = (th[j] - prev[j]) / dt;
                if (phase > 0 || k > 0) {
                    max_dv = fmax(max_dv, fabs(v - prev_v[j]));
                }
                max_dth = fmax(max_dth, fabs(th[j] - prev[j]));
                prev_v[j] = (float)v;
                prev[j] = th[j];
            }
        }
    }
    /* steady 5 Hz, 30 deg: peak velocity A w = 16.4 rad/s, per-step velocity change
     * A w^2 dt = 0.52 rad/s. A step in the gait would show as a velocity jump of several
     * rad/s in one step and an angle jump of up to 0.5 rad. */
    const double a = 30.0 * DEG, w = TWO_PI_D * 5.0;
    assert_true(max_dth <= 1.2 * a * w * dt + 1e-4);
    assert_true(max_dv <= 1.5 * a * w * w * dt);
}

static void test_cycle_locked_change(void **state)
{
    (void)state;
    pdfs_cpg_t c;
    new_cpg(&c);
    (void)pdfs_cpg_queue(&c, gait(2.0, 20.0, 0.0)); /* at rest: at once */
    assert_true(fabsf(c.tgt_nu - 2.0f) < 1e-6f);
    run(&c, 1700);
    (void)pdfs_cpg_queue(&c, gait(4.0, 30.0, 5.0));
    /* the target stays until the step where the lead wraps; then it is the new gait */
    int wraps = 0;
    for (int k = 0; k < 2000 && wraps == 0; k++) {
        const float before = c.tgt_nu;
        const bool wrapped = pdfs_cpg_step(&c);
        if (wrapped) {
            wraps++;
            assert_true(fabsf(before - 2.0f) < 1e-6f);
            assert_true(fabsf(c.tgt_nu - 4.0f) < 1e-6f);
            assert_true(fabsf(c.tgt_r - (float)(30.0 * DEG)) < 1e-6f);
            assert_true(c.phi[0] >= 0.0f && c.phi[0] < 0.1f);
        } else {
            assert_true(fabsf(c.tgt_nu - 2.0f) < 1e-6f);
        }
    }
    assert_int_equal(wraps, 1);
}

static void test_stop_ramp_and_rest(void **state)
{
    (void)state;
    pdfs_cpg_t c;
    new_cpg(&c);
    (void)pdfs_cpg_queue(&c, gait(3.0, 30.0, 10.0));
    run(&c, 2000);
    const float r0 = c.r, b0 = c.b;
    (void)pdfs_cpg_queue(&c, gait(5.0, 30.0, 10.0)); /* a queued gait is dropped by stop */
    pdfs_cpg_stop(&c);
    assert_true(c.tgt_r == 0.0f && c.tgt_b == 0.0f);
    assert_true(fabsf(c.tgt_nu - 3.0f) < 1e-6f); /* nu kept */
    float min_r = 1.0f;
    for (int k = 0; k < 300; k++) {
        (void)pdfs_cpg_step(&c);
        min_r = fminf(min_r, c.r);
    }
    /* a_stop = 40/s: critically damped, (1 + t/tau) exp(-t/tau), tau = 50 ms: 1.7 % at 0.3 s */
    assert_true(c.r < 0.02f * r0);
    assert_true(fabsf(c.b) < 0.02f * fabsf(b0));
    assert_true(min_r > -1e-6f); /* no overshoot */
    run(&c, 300);
    assert_true(pdfs_cpg_at_rest(&c));
    assert_true(fabsf(c.tgt_nu - 3.0f) < 1e-6f);
    /* at rest, a queued gait applies at once */
    (void)pdfs_cpg_queue(&c, gait(1.5, 12.0, 0.0));
    assert_true(fabsf(c.tgt_nu - 1.5f) < 1e-6f);
    assert_false(c.has_pending);
}

static void test_convergence_time_normal_gain(void **state)
{
    (void)state;
    pdfs_cpg_t c;
    new_cpg(&c);
    (void)pdfs_cpg_queue(&c, gait(4.0, 25.0, 0.0));
    run(&c, 600);
    /* a = 20/s: 98 % in about 0.6 s, no overshoot */
    assert_true(c.r > 0.98f * (float)(25.0 * DEG) && c.r <= (float)(25.0 * DEG) + 1e-6f);
    assert_true(c.nu > 0.98f * 4.0f && c.nu <= 4.0f + 1e-6f);
}

static void test_limits_enforced(void **state)
{
    (void)state;
    pdfs_cpg_t c;
    new_cpg(&c);
    assert_true(pdfs_cpg_apply(&c, gait(9.0, 45.0, -30.0)));
    assert_true(fabsf(c.tgt_nu - 5.0f) < 1e-6f);
    assert_true(fabsf(c.tgt_r - (float)(30.0 * DEG)) < 1e-6f);
    assert_true(fabsf(c.tgt_b + (float)(10.0 * DEG)) < 1e-6f);
    assert_true(pdfs_cpg_apply(&c, gait(0.2, 2.0, 0.0)));
    assert_true(fabsf(c.tgt_nu - 1.0f) < 1e-6f);
    assert_true(fabsf(c.tgt_r - (float)(10.0 * DEG)) < 1e-6f);
    pdfs_gait_t bad = {NAN, NAN, NAN};
    assert_true(pdfs_cpg_apply(&c, bad));
    assert_true(isfinite(c.tgt_nu) && isfinite(c.tgt_r) && c.tgt_b == 0.0f);
    assert_false(pdfs_cpg_apply(&c, gait(3.0, 20.0, 0.0)));
}

static void test_phases_bounded(void **state)
{
    (void)state;
    pdfs_cpg_t c;
    new_cpg(&c);
    (void)pdfs_cpg_queue(&c, gait(5.0, 20.0, 0.0));
    int wraps = 0;
    for (int k = 0; k < 60000; k++) { /* one minute */
        wraps += pdfs_cpg_step(&c);
        for (int j = 0; j < 3; j++) {
            assert_true(c.phi[j] > -3.0f * 3.1416f && c.phi[j] < 2.0f * 3.1416f);
        }
    }
    assert_true(wraps >= 295 && wraps <= 300); /* 5 Hz, minus the start-up */
}

static void test_sin_accuracy(void **state)
{
    (void)state;
    double worst = 0.0;
    for (int i = -200000; i <= 200000; i++) {
        const double x = (double)i * (8.0 * M_PI / 200000.0);
        worst = fmax(worst, fabs((double)pdfs_cpg_sin((float)x) - sin((double)(float)x)));
    }
    assert_true(worst < 1e-6);
}

#if defined(__has_include)
#if __has_include("../vectors/cpg_vectors.h")
#include "../vectors/cpg_vectors.h"
#define HAVE_CPG_VECTORS 1
#endif
#endif

#ifdef HAVE_CPG_VECTORS
/* the NumPy CPG's vectors: events issued after k steps, samples of the state after k steps,
 * the steps that wrapped. Angles within the vectors' tolerance (1e-4 rad: float32 here,
 * float64 there); targets, pending and stopping exactly; every wrap at the same step, or
 * one step apart where float32 and float64 cross 2 pi within rounding. */
static void test_shared_vectors(void **state)
{
    (void)state;
    assert_true(fabs(CV_DT - (double)PDFS_CPG_DT) < 1e-9); /* 1 ms (float32 here) */
    for (size_t s = 0; s < CV_N_SCENARIOS; s++) {
        const cv_scenario_t *sc = &cv_scenarios[s];
        pdfs_cpg_t c;
        pdfs_cpg_init(&c, (float)CV_A, (float)CV_A_STOP, (float)CV_W);
        size_t ei = 0, si = 0, wi = 0;
        double worst = 0.0;
        uint32_t wraps_seen = 0;
        for (uint32_t k = 0; k <= sc->n_steps; k++) {
            while (ei < sc->n_events && sc->events[ei].step == k) {
                const cv_event_t *e = &sc->events[ei++];
                pdfs_gait_t g = {(float)e->gait[0], (float)e->gait[1], (float)e->gait[2]};
                if (e->op == 0) {
                    (void)pdfs_cpg_queue(&c, g);
                } else if (e->op == 1) {
                    (void)pdfs_cpg_apply(&c, g);
                } else {
                    pdfs_cpg_stop(&c);
                }
            }
            while (si < sc->n_samples && sc->samples[si].step == k) {
                const cv_sample_t *e = &sc->samples[si++];
                float th[3];
                pdfs_cpg_angles(&c, th);
                for (int j = 0; j < 3; j++) {
                    worst = fmax(worst, fabs((double)th[j] - e->theta[j]));
                }
                worst = fmax(worst, fabs((double)c.r - e->r));
                worst = fmax(worst, fabs((double)c.b - e->b));
                assert_true(fabs((double)c.nu - e->nu) < 1e-4);
                assert_true(fabs((double)c.tgt_nu - e->targets[0]) < 1e-6);
                assert_true(fabs((double)c.tgt_r - e->targets[1]) < 1e-6);
                assert_true(fabs((double)c.tgt_b - e->targets[2]) < 1e-6);
                if (c.has_pending != (e->pending != 0) || c.stopping != (e->stopping != 0)) {
                    print_error("%s: step %u pending %d/%d stopping %d/%d\n", sc->name, k,
                                c.has_pending, e->pending, c.stopping, e->stopping);
                    fail();
                }
            }
            if (k == sc->n_steps) {
                break;
            }
            if (pdfs_cpg_step(&c)) {
                wraps_seen++;
                assert_true(wi < sc->n_wraps);
                const int32_t d = (int32_t)(k + 1u) - (int32_t)sc->wraps[wi++];
                if (d != 0) {
                    print_error("%s: wrap at step %u, NumPy at %u\n", sc->name, k + 1u, sc->wraps[wi - 1]);
                }
                assert_true(d >= -1 && d <= 1);
            }
        }
        if (worst >= CV_TOLERANCE_RAD) {
            print_error("%s: worst angle error %.3g rad\n", sc->name, worst);
        }
        assert_true(worst < CV_TOLERANCE_RAD);
        assert_int_equal(si, sc->n_samples);
        assert_int_equal(wraps_seen, sc->n_wraps);
        print_message("cpg_v1 %-18s %4u steps, %2u wraps, worst |dtheta| %.2g rad\n", sc->name,
                      sc->n_steps, sc->n_wraps, worst);
    }
}
#endif

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_phase_lags_head_to_tail),
        cmocka_unit_test(test_coupling_restores_lags),
        cmocka_unit_test(test_smooth_through_changes),
        cmocka_unit_test(test_cycle_locked_change),
        cmocka_unit_test(test_stop_ramp_and_rest),
        cmocka_unit_test(test_convergence_time_normal_gain),
        cmocka_unit_test(test_limits_enforced),
        cmocka_unit_test(test_phases_bounded),
        cmocka_unit_test(test_sin_accuracy),
#ifdef HAVE_CPG_VECTORS
        cmocka_unit_test(test_shared_vectors),
#endif
    };
    return cmocka_run_group_tests_name("cpg", tests, NULL, NULL);
}
