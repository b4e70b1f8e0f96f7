/*
 * Failsafes on the simulated board (docs/protocol.md "Failsafes"): host timeout ramps the
 * gait to rest and ends the trial at the documented time, and stops a gait set outside a
 * trial too; horizon and STOP end it; stale fixes hold the last action (onboard and host
 * mode, where SET_ACTION is then refused with E_FIX_STALE); a sensor that NACKs or holds the bus ends a trial cleanly
 * while the loop keeps running; the watchdog resets a stalled loop and the reset reason
 * reaches the next INFO.
 */
#include "../helpers/sim_harness.h"

#include "hal/hal.h"

#include <math.h>
#include <stdlib.h>

static int setup(void **state)
{
    (void)state;
    h_boot();
    return 0;
}

static void start_open_loop(uint32_t horizon_ms)
{
    uint8_t p[20];
    h_start(p, PDFS_MODE_OPEN_LOOP, 1000, 0, horizon_ms, 3000, 3000, 0);
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
}

static int32_t event_value(long i)
{
    return pdfs_msg_rd_i32(H.frames[i].payload + 6);
}

static uint32_t event_t_us(long i)
{
    return pdfs_msg_rd_u32(H.frames[i].payload);
}

static void test_host_timeout_ramps_to_rest(void **state)
{
    (void)state;
    start_open_loop(60000);
    const uint32_t t_last_host = g_pdfs_app.ctl.t_host_rx_us; /* START_TRIAL, the last frame */
    const size_t mark = H.n;
    h_run_ms(900);
    assert_true(g_pdfs_app.ctl.cpg.r > 0.45f); /* swimming at 30 deg */
    h_run_ms(1200);
    const long ev = h_find(PDFS_MSG_EVENT, PDFS_EVT_HOST_TIMEOUT, mark);
    assert_true(ev >= 0);
    /* 1000 ms after the last host frame, to within one 1 ms tick */
    const int32_t late_us = (int32_t)(event_t_us(ev) - t_last_host) - 1000000;
    assert_true(late_us >= 0 && late_us <= 1000);
    const long end = h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_ENDED, mark);
    assert_true(end >= 0);
    assert_int_equal(event_value(end), PDFS_END_HOST_TIMEOUT);
    /* ramped down within ~0.3 s of the timeout, now idle with the flag kept */
    assert_true(g_pdfs_app.ctl.cpg.r < 1e-3f);
    const pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_int_equal(t.state, PDFS_STATE_IDLE);
    assert_true(t.flags & PDFS_FLAG_HOST_TIMEOUT);
    assert_false(t.flags & PDFS_FLAG_TRIAL);
    /* the ramp itself: telemetry amplitude decays, never jumps */
    int saw_ramp = 0;
    uint16_t prev_amp = 0xFFFF;
    for (size_t i = (size_t)ev; i < H.n; i++) {
        if (H.frames[i].type == PDFS_MSG_TELEMETRY) {
            const pdfs_msg_telemetry_t s = h_telemetry(i);
            if (s.state == PDFS_STATE_RAMP_DOWN) {
                saw_ramp = 1;
                assert_true(s.flags & PDFS_FLAG_RAMP_DOWN);
            }
            if (prev_amp != 0xFFFF) {
                assert_true(s.amp_cdeg <= prev_amp);
            }
            prev_amp = s.amp_cdeg;
        }
    }
    assert_true(saw_ramp);
}

static void test_traffic_keeps_trial_alive(void **state)
{
    (void)state;
    start_open_loop(60000);
    const size_t mark = H.n;
    for (int i = 0; i < 60; i++) { /* 3 s of 20 Hz fixes */
        h_send_posfix(0.1 * i, 0.0, 0.0);
        h_run_ms(50);
    }
    assert_true(h_find(PDFS_MSG_EVENT, PDFS_EVT_HOST_TIMEOUT, mark) < 0);
    assert_int_equal(g_pdfs_app.ctl.state, PDFS_STATE_TRIAL);
    /* a longer timeout parameter is honoured (set before the trial) */
}

static void test_horizon_and_stop_end_trial(void **state)
{
    (void)state;
    size_t mark = H.n;
    start_open_loop(1000);
    for (int i = 0; i < 30; i++) {
        h_send_posfix(0.0, 0.0, 0.0);
        h_run_ms(50);
    }
    long end = h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_ENDED, mark);
    assert_true(end >= 0);
    assert_int_equal(event_value(end), PDFS_END_HORIZON);
    const long started = h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_STARTED, mark);
    assert_true(started >= 0);
    const int32_t dur = (int32_t)(event_t_us(end) - event_t_us(started));
    assert_true(abs(dur - 1000000) <= 1000);
    /* every telemetry frame after the end carries the reason in flags END (+1); none before */
    for (size_t i = (size_t)started; i < H.n; i++) {
        if (H.frames[i].type == PDFS_MSG_TELEMETRY) {
            const unsigned e = (h_telemetry(i).flags & PDFS_FLAG_END_MASK) >> PDFS_FLAG_END_SHIFT;
            assert_int_equal(e, i > (size_t)end ? PDFS_END_HORIZON + 1u : 0u);
        }
    }
    h_run_ms(500);
    assert_int_equal((h_last_telemetry().flags & PDFS_FLAG_END_MASK) >> PDFS_FLAG_END_SHIFT, PDFS_END_HORIZON + 1u);
    mark = H.n;
    start_open_loop(60000);
    h_run_ms(300);
    /* a new trial clears it */
    assert_int_equal(h_last_telemetry().flags & PDFS_FLAG_END_MASK, 0u);
    uint8_t reason = 0;
    h_expect_ack(PDFS_MSG_STOP, &reason, 1);
    h_run_ms(20);
    end = h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_ENDED, mark);
    assert_true(end >= 0);
    assert_int_equal(event_value(end), PDFS_END_STOP);
    assert_int_equal((h_last_telemetry().flags & PDFS_FLAG_END_MASK) >> PDFS_FLAG_END_SHIFT, PDFS_END_STOP + 1u);
}

static void test_stale_fix_holds_action(void **state)
{
    (void)state;
    uint8_t p[20];
    /* fixes at 20 Hz first: the policy decides */
    for (int i = 0; i < 5; i++) {
        h_send_posfix(0.0, 0.0, 0.0);
        h_run_ms(50);
    }
    size_t mark = H.n;
    h_start(p, PDFS_MODE_ONBOARD, 2000, 500, 30000, 0, 0, 0);
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    /* 4 s: at least 3 decisions whatever gait the compiled-in policy picks (cycles of at most
     * 1.2 s at 1 Hz from rest) */
    for (int i = 0; i < 80; i++) {
        h_send_posfix(0.01 * i, 0.0, 0.0);
        h_run_ms(50);
    }
    size_t n_policy = 0;
    for (size_t i = mark; i < H.n; i++) {
        if (H.frames[i].type == PDFS_MSG_CYCLE) {
            assert_int_equal(H.frames[i].payload[6], PDFS_DECIDED_ONBOARD);
            n_policy++;
        }
    }
    assert_true(n_policy >= 3);
    /* fixes stop; the host keeps pinging: decisions after 500 ms hold the last action */
    mark = H.n;
    for (int i = 0; i < 40; i++) {   /* 4 s: >= 2 held decisions even at 1 Hz */
        (void)h_send(PDFS_MSG_PING, NULL, 0);
        h_run_ms(100);
    }
    const long stale_ev = h_find(PDFS_MSG_EVENT, PDFS_EVT_STALE_FIX, mark);
    assert_true(stale_ev >= 0);
    /* the action of the last policy decision before the fix went stale */
    int16_t held[3] = {0, 0, 0};
    for (long i = stale_ev; i-- > 0;) {
        if (H.frames[i].type == PDFS_MSG_CYCLE && H.frames[i].payload[6] == PDFS_DECIDED_ONBOARD) {
            for (int k = 0; k < 3; k++) {
                held[k] = pdfs_msg_rd_i16(H.frames[i].payload + 56 + 2 * k);
            }
            break;
        }
    }
    size_t n_held = 0;
    for (size_t i = (size_t)stale_ev; i < H.n; i++) {
        if (H.frames[i].type == PDFS_MSG_CYCLE) {
            assert_int_equal(H.frames[i].payload[6], PDFS_DECIDED_HELD_STALE);
            for (int k = 0; k < 3; k++) {
                assert_int_equal(pdfs_msg_rd_i16(H.frames[i].payload + 56 + 2 * k), held[k]);
            }
            /* the observation is still computed and reported: fix_age > 0.5 s */
            assert_true(pdfs_msg_rd_f32(H.frames[i].payload + 8 + 4 * 11) > 0.5f);
            n_held++;
        }
    }
    assert_true(n_held >= 2);
    assert_true(h_last_telemetry().flags & PDFS_FLAG_STALE_FIX);
    /* fixes come back: FIX_OK and policy decisions again */
    mark = H.n;
    for (int i = 0; i < 30; i++) {
        h_send_posfix(0.5, 0.0, 0.0);
        h_run_ms(50);
    }
    assert_true(h_find(PDFS_MSG_EVENT, PDFS_EVT_FIX_OK, mark) >= 0);
    assert_false(h_last_telemetry().flags & PDFS_FLAG_STALE_FIX);
}

static void sensor_fault_case(int device, int fault, int end_reason, uint16_t flag)
{
    h_boot();
    start_open_loop(60000);
    for (int i = 0; i < 10; i++) {
        h_send_posfix(0.0, 0.0, 0.0);
        h_run_ms(50);
    }
    const size_t mark = H.n;
    const uint32_t t_fault = hal_time_us();
    pdfs_sim_fault_device(device, fault);
    /* the host keeps talking; the loop must keep answering within milliseconds */
    for (int i = 0; i < 20; i++) {
        const uint8_t seq = h_send(PDFS_MSG_PING, NULL, 0);
        assert_non_null(h_wait_reply(PDFS_MSG_PING, seq, 15));
        h_run_ms(40);
    }
    const long ev = h_find(PDFS_MSG_EVENT, PDFS_EVT_SENSOR_FAULT, mark);
    assert_true(ev >= 0);
    assert_int_equal(event_value(ev), device);
    /* declared after 3 failed samples: within 40 ms of the fault */
    assert_true(event_t_us(ev) - t_fault <= 40000u);
    const long end = h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_ENDED, mark);
    assert_true(end >= 0);
    assert_int_equal(event_value(end), end_reason);
    /* telemetry kept its 100 Hz through the fault, with the fault flagged */
    size_t n_tel = 0;
    uint32_t prev_t = 0, first_t = 0;
    for (size_t i = mark; i < H.n; i++) {
        if (H.frames[i].type == PDFS_MSG_TELEMETRY) {
            const pdfs_msg_telemetry_t t = h_telemetry(i);
            if (n_tel > 0) {
                assert_int_equal(t.t_us - prev_t, 10000);
            }
            if (n_tel == 0) {
                first_t = t.t_us;
            }
            prev_t = t.t_us;
            n_tel++;
        }
    }
    /* every 10 ms sample arrived, over the ~1 s of the fault */
    assert_true(n_tel >= 80);
    assert_int_equal((prev_t - first_t) / 10000u + 1u, n_tel);
    const pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_true(t.flags & flag);
    assert_int_equal(t.state, PDFS_STATE_FAULT);
    /* a trial cannot start while the sensor is faulted */
    uint8_t p[20];
    h_start(p, PDFS_MODE_OPEN_LOOP, 0, 0, 5000, 3000, 2000, 0);
    (void)h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 17);
    /* the sensor answers again: re-initialised within the 1 s retry, fault cleared */
    pdfs_sim_fault_device(device, PDFS_SIM_FAULT_NONE);
    for (int i = 0; i < 13; i++) {
        (void)h_send(PDFS_MSG_PING, NULL, 0);
        h_run_ms(100);
    }
    const pdfs_msg_telemetry_t t2 = h_last_telemetry();
    assert_false(t2.flags & flag);
    assert_int_equal(t2.state, PDFS_STATE_IDLE);
    h_start(p, PDFS_MODE_OPEN_LOOP, 0, 0, 5000, 3000, 2000, 0);
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
}

static void test_idle_gait_host_timeout(void **state)
{
    (void)state;
    /* SET_GAIT outside a trial: the fish swims, and a host that goes silent stops it */
    uint8_t g[6];
    h_gait(g, 3000, 2000, 0);
    h_expect_ack(PDFS_MSG_SET_GAIT, g, 6);
    const uint32_t t_last_host = g_pdfs_app.ctl.t_host_rx_us;
    const size_t mark = H.n;
    h_run_ms(900);
    assert_true(g_pdfs_app.ctl.cpg.r > 0.3f);
    h_run_ms(1600);
    const long ev = h_find(PDFS_MSG_EVENT, PDFS_EVT_HOST_TIMEOUT, mark);
    assert_true(ev >= 0);
    const int32_t late_us = (int32_t)(event_t_us(ev) - t_last_host) - 1000000;
    assert_true(late_us >= 0 && late_us <= 1000);
    assert_true(h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_ENDED, mark) < 0); /* no trial to end */
    assert_true(g_pdfs_app.ctl.cpg.r < 1e-3f);                          /* at rest */
    assert_true(h_find(PDFS_MSG_EVENT, PDFS_EVT_HOST_TIMEOUT, ev + 1) < 0); /* once */
    pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_int_equal(t.state, PDFS_STATE_IDLE);
    assert_true(t.flags & PDFS_FLAG_HOST_TIMEOUT);
    assert_int_equal(t.amp_cdeg, 0);
    /* the flag says the host is silent now: the next host frame clears it */
    h_expect_ack(PDFS_MSG_PING, NULL, 0);
    h_run_ms(30);
    t = h_last_telemetry();
    assert_false(t.flags & PDFS_FLAG_HOST_TIMEOUT);
    /* a host that keeps talking keeps the idle gait */
    h_expect_ack(PDFS_MSG_SET_GAIT, g, 6);
    h_run_ms_host_alive(3000);
    assert_true(g_pdfs_app.ctl.cpg.r > 0.3f);
}

static void test_stale_fix_holds_host_action(void **state)
{
    (void)state;
    for (int i = 0; i < 3; i++) {
        h_send_posfix(0.0, 0.0, 0.0);
        h_run_ms(50);
    }
    uint8_t p[20];
    h_start(p, PDFS_MODE_HOST, 2000, 0, 60000, 0, 0, 0);
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    uint8_t a[6] = {0};
    pdfs_msg_wr_i16(a, 5000); /* 4 Hz, 20 deg */
    h_expect_ack(PDFS_MSG_SET_ACTION, a, 6);
    for (int i = 0; i < 20; i++) { /* 1 s of fixes: swimming at 4 Hz */
        h_send_posfix(0.0, 0.0, 0.0);
        h_run_ms(50);
    }
    assert_true(fabsf(g_pdfs_app.ctl.cpg.tgt_nu - 4.0f) < 1e-5f);
    /* fixes stop, the host keeps pinging: once the fix is stale at a decision, the action
     * is held (decided_by 3) and SET_ACTION is refused with E_FIX_STALE */
    size_t mark = H.n;
    for (int i = 0; i < 20; i++) {
        (void)h_send(PDFS_MSG_PING, NULL, 0);
        h_run_ms(100);
    }
    const long stale_ev = h_find(PDFS_MSG_EVENT, PDFS_EVT_STALE_FIX, mark);
    assert_true(stale_ev >= 0);
    size_t n_held = 0;
    for (size_t i = (size_t)stale_ev; i < H.n; i++) {
        if (H.frames[i].type == PDFS_MSG_CYCLE) {
            assert_int_equal(H.frames[i].payload[6], PDFS_DECIDED_HELD_STALE);
            assert_int_equal(pdfs_msg_rd_i16(H.frames[i].payload + 56), 5000);
            n_held++;
        }
    }
    assert_true(n_held >= 2);
    pdfs_msg_wr_i16(a, -5000); /* 2 Hz */
    assert_int_equal(h_expect_nack(PDFS_MSG_SET_ACTION, a, 6, 20), 0);
    assert_true(fabsf(g_pdfs_app.ctl.cpg.tgt_nu - 4.0f) < 1e-5f); /* held */
    assert_true(h_last_telemetry().flags & PDFS_FLAG_STALE_FIX);
    /* fixes again: FIX_OK at the next decision, the host decides again */
    mark = H.n;
    long ok = -1;
    for (int i = 0; i < 30 && ok < 0; i++) {
        h_send_posfix(0.1, 0.0, 0.0);
        h_run_ms(50);
        ok = h_find(PDFS_MSG_EVENT, PDFS_EVT_FIX_OK, mark);
    }
    assert_true(ok >= 0);
    h_expect_ack(PDFS_MSG_SET_ACTION, a, 6);
    /* the trial ends: STALE_FIX describes decisions and is clear outside a trial */
    for (int i = 0; i < 40; i++) { /* 2 s without fixes: stale again */
        (void)h_send(PDFS_MSG_PING, NULL, 0);
        h_run_ms(50);
    }
    assert_true(h_last_telemetry().flags & PDFS_FLAG_STALE_FIX);
    uint8_t stop = 0;
    h_expect_ack(PDFS_MSG_STOP, &stop, 1);
    h_run_ms_host_alive(600);
    const pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_int_equal(t.state, PDFS_STATE_IDLE);
    assert_false(t.flags & PDFS_FLAG_STALE_FIX);
}

static void test_sensor_fault_stops_an_idle_gait(void **state)
{
    (void)state;
    h_boot();
    uint8_t g[6];
    h_gait(g, 3000, 2000, 0);
    h_expect_ack(PDFS_MSG_SET_GAIT, g, 6);
    h_run_ms_host_alive(800);
    assert_true(g_pdfs_app.ctl.cpg.r > 0.3f);
    const size_t mark = H.n;
    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_NACK);
    h_run_ms_host_alive(600);
    assert_true(h_find(PDFS_MSG_EVENT, PDFS_EVT_SENSOR_FAULT, mark) >= 0);
    assert_true(h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_ENDED, mark) < 0);
    assert_true(g_pdfs_app.ctl.cpg.r < 1e-3f); /* at rest, the host alive all along */
    assert_int_equal(h_last_telemetry().state, PDFS_STATE_FAULT);
    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_NONE);
}

static void test_imu_nack_ends_trial(void **state)
{
    (void)state;
    sensor_fault_case(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_NACK, PDFS_END_IMU_FAULT, PDFS_FLAG_IMU_FAULT);
}

static void test_imu_hang_ends_trial(void **state)
{
    (void)state;
    sensor_fault_case(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_HANG, PDFS_END_IMU_FAULT, PDFS_FLAG_IMU_FAULT);
}

static void test_power_hang_ends_trial(void **state)
{
    (void)state;
    sensor_fault_case(PDFS_SIM_DEV_POWER, PDFS_SIM_FAULT_HANG, PDFS_END_POWER_FAULT,
                      PDFS_FLAG_POWER_FAULT);
}

static void test_power_nack_ends_trial(void **state)
{
    (void)state;
    sensor_fault_case(PDFS_SIM_DEV_POWER, PDFS_SIM_FAULT_NACK, PDFS_END_POWER_FAULT,
                      PDFS_FLAG_POWER_FAULT);
}

static void test_sensor_missing_at_boot(void **state)
{
    (void)state;
    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_NACK);
    pdfs_sim_reset(HAL_RESET_PIN);
    h_run_ms(50);
    assert_true(h_find(PDFS_MSG_EVENT, PDFS_EVT_SENSOR_FAULT, 0) >= 0);
    const pdfs_msg_info_t info = h_hello();
    assert_int_equal(info.state, PDFS_STATE_FAULT);
    assert_int_equal(info.reset_reason, HAL_RESET_PIN);
    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_NONE);
}

static void test_watchdog_resets_stalled_loop(void **state)
{
    (void)state;
    start_open_loop(60000);
    h_run_ms(500);
    const size_t mark = H.n;
    pdfs_sim_stall_ms(5000);
    h_run_ms(400);
    /* the 1 kHz guard already brought the gait down while the loop was stalled */
    assert_true(g_pdfs_app.ctl.cpg.tgt_r == 0.0f);
    assert_int_equal(pdfs_sim_reset_count(HAL_RESET_WATCHDOG), 0);
    h_run_ms(2000); /* watchdog 2 s after the last kick */
    assert_int_equal(pdfs_sim_reset_count(HAL_RESET_WATCHDOG), 1);
    const long boot = h_find(PDFS_MSG_EVENT, PDFS_EVT_BOOT, mark);
    assert_true(boot >= 0);
    assert_int_equal(event_value(boot), HAL_RESET_WATCHDOG);
    const pdfs_msg_info_t info = h_hello();
    assert_int_equal(info.reset_reason, HAL_RESET_WATCHDOG);
    assert_int_equal(info.state, PDFS_STATE_IDLE);
    assert_true(h_last_telemetry().flags & PDFS_FLAG_WDT_RESET);
    /* no further resets once the loop runs */
    h_run_ms(3000);
    assert_int_equal(pdfs_sim_reset_count(HAL_RESET_WATCHDOG), 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_host_timeout_ramps_to_rest, setup),
        cmocka_unit_test_setup(test_traffic_keeps_trial_alive, setup),
        cmocka_unit_test_setup(test_horizon_and_stop_end_trial, setup),
        cmocka_unit_test_setup(test_stale_fix_holds_action, setup),
        cmocka_unit_test_setup(test_idle_gait_host_timeout, setup),
        cmocka_unit_test_setup(test_stale_fix_holds_host_action, setup),
        cmocka_unit_test(test_imu_nack_ends_trial),
        cmocka_unit_test(test_sensor_fault_stops_an_idle_gait),
        cmocka_unit_test(test_imu_hang_ends_trial),
        cmocka_unit_test(test_power_hang_ends_trial),
        cmocka_unit_test(test_power_nack_ends_trial),
        cmocka_unit_test_setup(test_sensor_missing_at_boot, setup),
        cmocka_unit_test_setup(test_watchdog_resets_stalled_loop, setup),
    };
    return cmocka_run_group_tests_name("failsafe", tests, NULL, NULL);
}
