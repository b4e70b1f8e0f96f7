/*
 * Cycle-locked decisions on the simulated board (docs/contracts.md 3-5): the onboard
 * policy is evaluated once per cycle at the lead wrap on the observation built on board,
 * its output is exactly the int8 kernel's on that observation and becomes the CPG target
 * at the same step; host mode applies SET_ACTION at once inside the window and at the next
 * wrap when late; open loop reports its gait as the action.
 */
#include "../helpers/sim_harness.h"

#include <math.h>
#include <stdlib.h>

#include "pdfs/control.h"
#include "pdfs/policy.h"

static int setup(void **state)
{
    (void)state;
    h_boot();
    return 0;
}

static void cycle_at(size_t i, pdfs_msg_cycle_t *m)
{
    const uint8_t *p = H.frames[i].payload;
    assert_int_equal(H.frames[i].len, PDFS_LEN_CYCLE);
    m->t_us = pdfs_msg_rd_u32(p);
    m->cycle = pdfs_msg_rd_u16(p + 4);
    m->decided_by = p[6];
    for (int k = 0; k < 12; k++) {
        m->obs[k] = pdfs_msg_rd_f32(p + 8 + 4 * k);
    }
    for (int k = 0; k < 3; k++) {
        m->action[k] = pdfs_msg_rd_i16(p + 56 + 2 * k);
    }
    m->freq_mhz = pdfs_msg_rd_u16(p + 62);
    m->amp_cdeg = pdfs_msg_rd_u16(p + 64);
    m->bias_cdeg = pdfs_msg_rd_i16(p + 66);
}

/* swim an onboard trial with 20 Hz fixes along a line; returns the index after START */
static size_t run_onboard(int seconds)
{
    for (int i = 0; i < 4; i++) {
        h_send_posfix(0.0, 0.0, 0.1);
        h_run_ms(50);
    }
    uint8_t p[20];
    h_start(p, PDFS_MODE_ONBOARD, 1500, -300, 60000, 0, 0, 0);
    const size_t mark = H.n;
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    for (int i = 0; i < seconds * 20; i++) {
        h_send_posfix(0.002 * i, 0.0005 * i, 0.1);
        pdfs_sim_set_power(7.4f, 0.5f + 0.001f * (float)i);
        h_run_ms(50);
    }
    return mark;
}

static void test_onboard_policy_each_cycle(void **state)
{
    (void)state;
    const size_t mark = run_onboard(6);
    pdfs_policy_t pol;
    assert_int_equal(pdfs_policy_load(&pol, pdfs_policy_default_blob, pdfs_policy_default_blob_len), 0);
    size_t n = 0;
    uint32_t prev_t = 0;
    float prev_a[3] = {0, 0, 0};
    int has_prev = 0;
    for (size_t i = mark; i < H.n; i++) {
        if (H.frames[i].type != PDFS_MSG_CYCLE) {
            continue;
        }
        pdfs_msg_cycle_t m;
        cycle_at(i, &m);
        assert_int_equal(m.cycle, n);
        assert_int_equal(m.decided_by, PDFS_DECIDED_ONBOARD);
        /* the firmware's action is the kernel's on the reported observation */
        float a[3];
        assert_int_equal(pdfs_policy_infer(&pol, m.obs, a, NULL), 0);
        for (int k = 0; k < 3; k++) {
            assert_int_equal(m.action[k], (int16_t)lroundf(a[k] * 10000.0f));
        }
        /* the gait target set at that step: act_offset + act_gain * a, in the ranges */
        pdfs_gait_t g = {pol.act_offset[0] + pol.act_gain[0] * a[0],
                         (pol.act_offset[1] + pol.act_gain[1] * a[1]) * 0.0174532925f,
                         (pol.act_offset[2] + pol.act_gain[2] * a[2]) * 0.0174532925f};
        (void)pdfs_gait_clamp(&g);
        assert_true(abs((int)m.freq_mhz - (int)lroundf(g.freq_hz * 1000.0f)) <= 1);
        assert_true(abs((int)m.amp_cdeg - (int)lroundf(g.amp_rad * 5729.578f)) <= 1);
        assert_true(abs((int)m.bias_cdeg - (int)lroundf(g.bias_rad * 5729.578f)) <= 1);
        /* obs_v1 on board: the previous action, the cycle duration, the target offset */
        if (has_prev) {
            for (int k = 0; k < 3; k++) {
                assert_true(fabsf(m.obs[PDFS_OBS_A_PREV0 + k] - prev_a[k]) < 1e-6f);
            }
            assert_true(fabsf(m.obs[PDFS_OBS_T_CYC] - (float)(m.t_us - prev_t) * 1e-6f) < 1e-5f);
            /* once per swim cycle: 1 / f of the gait in force, f in [1, 5] Hz, plus the phase
             * the second-order frequency filter loses while nu converges (at most F * 4 / a of a
             * cycle, a = 20 /s: 0.2 s at 1 Hz, from rest) */
            assert_true(m.t_us - prev_t >= 190000u && m.t_us - prev_t <= 1300000u);
            assert_true(m.obs[PDFS_OBS_P_CYC] > 0.5f * 7.4f * 0.5f);
            assert_true(m.obs[PDFS_OBS_FIX_AGE] <= 0.051f);
        } else {
            assert_true(m.obs[PDFS_OBS_T_CYC] == 0.0f);
            assert_true(m.obs[PDFS_OBS_A_PREV0] == 0.0f);
        }
        if (!(m.obs[PDFS_OBS_T_LEFT] <= 60.0f && m.obs[PDFS_OBS_T_LEFT] > 50.0f)) {
            print_error("cycle %u t_left %g\n", m.cycle, (double)m.obs[PDFS_OBS_T_LEFT]);
        }
        assert_true(m.obs[PDFS_OBS_T_LEFT] <= 60.0f && m.obs[PDFS_OBS_T_LEFT] > 50.0f);
        for (int k = 0; k < 3; k++) {
            prev_a[k] = a[k];
        }
        prev_t = m.t_us;
        has_prev = 1;
        n++;
    }
    assert_true(n >= 6);
    /* telemetry carries the action and the mode flag */
    const pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_true(t.flags & PDFS_FLAG_MODE_ONBOARD);
    for (int k = 0; k < 3; k++) {
        assert_true(abs((int)t.action[k] - (int)lroundf(prev_a[k] * 127.0f)) <= 1);
    }
}

static void test_decision_applies_at_the_wrap(void **state)
{
    (void)state;
    (void)run_onboard(2);
    /* white box: at the tick where the lead wraps, the new target is in place */
    const pdfs_cpg_t *cpg = &g_pdfs_app.ctl.cpg;
    const uint16_t c0 = g_pdfs_app.ctl.cycle;
    int steps = 0;
    while (g_pdfs_app.ctl.cycle == c0 && steps < 2000) {
        pdfs_sim_advance_us(1000);
        steps++;
    }
    assert_true(g_pdfs_app.ctl.cycle == c0 + 1u);
    /* the lead phase just wrapped (within one or two ticks of 0) */
    assert_true(cpg->phi[0] >= 0.0f && cpg->phi[0] < 0.07f);
    pdfs_gait_t g;
    const float *a = g_pdfs_app.ctl.action;
    const pdfs_policy_t *pol = &g_pdfs_app.ctl.policy.active;
    g.freq_hz = pol->act_offset[0] + pol->act_gain[0] * a[0];
    g.amp_rad = (pol->act_offset[1] + pol->act_gain[1] * a[1]) * 0.0174532925f;
    g.bias_rad = (pol->act_offset[2] + pol->act_gain[2] * a[2]) * 0.0174532925f;
    (void)pdfs_gait_clamp(&g);
    assert_true(fabsf(cpg->tgt_nu - g.freq_hz) < 1e-5f);
    assert_true(fabsf(cpg->tgt_r - g.amp_rad) < 1e-5f);
}

static void test_host_mode_window(void **state)
{
    (void)state;
    uint8_t p[20];
    /* one fix, and a stale limit longer than this test: every decision is the host's
     * (a stale fix holds the action: test_failsafe) */
    uint8_t ps[6];
    pdfs_msg_wr_u16(ps, PDFS_PARAM_FIX_STALE_MS);
    pdfs_msg_wr_f32(ps + 2, 5000.0f);
    (void)h_request(PDFS_MSG_PARAM_SET, ps, 6);
    h_send_posfix(0.0, 0.0, 0.0);
    h_start(p, PDFS_MODE_HOST, 1000, 0, 60000, 0, 0, 0);
    size_t mark = H.n;
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    h_run_ms(20); /* the CYCLE follows the ACK and two EVENTs on the line (~10 ms) */
    long c = h_find(PDFS_MSG_CYCLE, -1, mark);
    assert_true(c >= 0);
    assert_int_equal(H.frames[c].payload[6], PDFS_DECIDED_HOST);
    /* answer inside the window: applied at once */
    uint8_t a[6];
    pdfs_msg_wr_i16(a, 5000);   /* 4 Hz */
    pdfs_msg_wr_i16(a + 2, 0);  /* 20 deg */
    pdfs_msg_wr_i16(a + 4, -5000); /* -5 deg */
    h_expect_ack(PDFS_MSG_SET_ACTION, a, 6);
    assert_true(fabsf(g_pdfs_app.ctl.cpg.tgt_nu - 4.0f) < 1e-5f);
    /* keep answering each CYCLE at once for 2 s: every decision is the host's */
    for (int k = 0; k < 40; k++) {
        mark = H.n;
        h_run_ms(50);
        const long ci = h_find(PDFS_MSG_CYCLE, -1, mark);
        if (ci >= 0) {
            assert_int_equal(H.frames[ci].payload[6], PDFS_DECIDED_HOST);
            h_expect_ack(PDFS_MSG_SET_ACTION, a, 6);
        } else {
            (void)h_send(PDFS_MSG_PING, NULL, 0);
        }
    }
    /* now answer late (300 ms after the wrap, window 100 ms): the target waits for the
     * next wrap, whose CYCLE says the host was late */
    mark = H.n;
    long ci = -1;
    for (int k = 0; k < 100 && ci < 0; k++) {
        h_run_ms(5);
        ci = h_find(PDFS_MSG_CYCLE, -1, mark);
    }
    assert_true(ci >= 0);
    h_run_ms(150);
    pdfs_msg_wr_i16(a, -5000); /* 2 Hz */
    h_expect_ack(PDFS_MSG_SET_ACTION, a, 6);
    assert_true(fabsf(g_pdfs_app.ctl.cpg.tgt_nu - 4.0f) < 1e-5f); /* not yet */
    mark = H.n;
    ci = -1;
    for (int k = 0; k < 200 && ci < 0; k++) {
        h_run_ms(5);
        ci = h_find(PDFS_MSG_CYCLE, -1, mark);
    }
    assert_true(ci >= 0);
    assert_int_equal(H.frames[ci].payload[6], PDFS_DECIDED_HELD_LATE);
    assert_true(fabsf(g_pdfs_app.ctl.cpg.tgt_nu - 2.0f) < 1e-5f); /* applied at the wrap */
    assert_int_equal(pdfs_msg_rd_i16(H.frames[ci].payload + 56), -5000);
    assert_true(h_last_telemetry().flags & PDFS_FLAG_MODE_HOST);
}

static void test_open_loop_reports_gait(void **state)
{
    (void)state;
    uint8_t p[20];
    h_start(p, PDFS_MODE_OPEN_LOOP, 0, 0, 60000, 4000, 1500, -500);
    const size_t mark = H.n;
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    for (int i = 0; i < 40; i++) {
        h_send_posfix(0.0, 0.0, 0.0);
        h_run_ms(50);
    }
    size_t n = 0;
    for (size_t i = mark; i < H.n; i++) {
        if (H.frames[i].type == PDFS_MSG_CYCLE) {
            pdfs_msg_cycle_t m;
            cycle_at(i, &m);
            assert_int_equal(m.decided_by, PDFS_DECIDED_OPEN_LOOP);
            assert_int_equal(m.action[0], 5000);  /* (4 - 3) / 2 */
            assert_int_equal(m.action[1], -5000); /* (15 - 20) / 10 */
            assert_int_equal(m.action[2], -5000); /* -5 / 10 */
            assert_int_equal(m.freq_mhz, 4000);
            n++;
        }
    }
    assert_true(n >= 7); /* 4 Hz for 2 s, after the convergence */
    /* a SET_GAIT during the open-loop trial is cycle locked */
    uint8_t g[6];
    h_gait(g, 2000, 2000, 0);
    h_expect_ack(PDFS_MSG_SET_GAIT, g, 6);
    assert_true(fabsf(g_pdfs_app.ctl.cpg.tgt_nu - 4.0f) < 1e-5f);
    assert_true(g_pdfs_app.ctl.cpg.has_pending);
    h_run_ms(300);
    assert_true(fabsf(g_pdfs_app.ctl.cpg.tgt_nu - 2.0f) < 1e-5f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_onboard_policy_each_cycle, setup),
        cmocka_unit_test_setup(test_decision_applies_at_the_wrap, setup),
        cmocka_unit_test_setup(test_host_mode_window, setup),
        cmocka_unit_test_setup(test_open_loop_reports_gait, setup),
    };
    return cmocka_run_group_tests_name("decisions", tests, NULL, NULL);
}
