/*
 * Telemetry and the link: 100 Hz sampling from the 10 ms timer whatever the main loop's
 * speed, timestamps and sequence numbers, content (sensors, setpoints, gait), link budget
 * at the default baud, whole-frame drops counted in tel_dropped when the TX ring lacks room.
 */
#include "../helpers/sim_harness.h"

#include <math.h>
#include <stdlib.h>

static int setup(void **state)
{
    (void)state;
    h_boot();
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    pdfs_sim_set_loop_period_us(100);
    return 0;
}

static void check_stream(size_t from, size_t *n_out, uint32_t *lost_seq)
{
    size_t n = 0;
    uint32_t prev_seq = 0, prev_t = 0, gaps = 0;
    for (size_t i = from; i < H.n; i++) {
        if (H.frames[i].type != PDFS_MSG_TELEMETRY) {
            continue;
        }
        const pdfs_msg_telemetry_t t = h_telemetry(i);
        if (n > 0) {
            assert_true(t.tel_seq > prev_seq);
            gaps += t.tel_seq - prev_seq - 1u;
            /* sampled on the 10 ms timer: timestamps are whole periods apart */
            assert_int_equal((t.t_us - prev_t) % 10000u, 0);
            assert_int_equal((t.t_us - prev_t) / 10000u, t.tel_seq - prev_seq);
        }
        prev_seq = t.tel_seq;
        prev_t = t.t_us;
        n++;
    }
    *n_out = n;
    *lost_seq = gaps;
}

static void test_100hz_from_timer(void **state)
{
    (void)state;
    const size_t mark = H.n;
    h_run_ms(2000);
    size_t n;
    uint32_t gaps;
    check_stream(mark, &n, &gaps);
    assert_true(n >= 199 && n <= 201);
    assert_int_equal(gaps, 0);
    const pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_int_equal(t.accel[2], 8192); /* the models' resting values */
    assert_int_equal(t.bus_mv, 7400);
    assert_int_equal(t.tel_dropped, 0);
}

static void test_rate_independent_of_loop_speed(void **state)
{
    (void)state;
    /* a main loop 50x slower (5 ms per iteration): still every 10 ms sample, none lost */
    pdfs_sim_set_loop_period_us(5000);
    h_run_ms(100);
    size_t mark = H.n;
    h_run_ms(2000);
    size_t n;
    uint32_t gaps;
    check_stream(mark, &n, &gaps);
    assert_true(n >= 199 && n <= 201);
    assert_int_equal(gaps, 0);
    /* a loop slower than the sample queue (60 ms): samples keep their 10 ms timestamps;
     * those the loop could not take are counted as dropped, never sent late or merged */
    pdfs_sim_set_loop_period_us(60000);
    h_run_ms(200);
    const uint16_t d0 = h_last_telemetry().tel_dropped;
    mark = H.n;
    h_run_ms(3000);
    check_stream(mark, &n, &gaps);
    const uint16_t d1 = h_last_telemetry().tel_dropped;
    assert_true(gaps > 0);
    /* tel_seq gaps minus the growth of tel_dropped = link losses = 0 here */
    /* (tel_dropped in a frame counts drops up to its sending, which may include newer
     * samples the full queue refused: the two window edges differ by up to one loop
     * iteration's samples, 6) */
    assert_true(abs((int)gaps - (int)(d1 - d0)) <= 6);
    assert_true(n + gaps >= 290 && n + gaps <= 301); /* 3 s of samples, edges as above */
}

static void test_content_follows_state(void **state)
{
    (void)state;
    const float f[3] = {0.5f, -0.25f, 9.80665f};
    const float w[3] = {0.01f, 0.02f, -0.3f};
    pdfs_sim_set_imu(f, w, 30.0f);
    pdfs_sim_set_power(7.2f, 1.5f);
    uint8_t g[6];
    h_gait(g, 2000, 2500, 300);
    h_expect_ack(PDFS_MSG_SET_GAIT, g, 6);
    h_run_ms_host_alive(1500);
    const pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_int_equal(t.accel[0], (int)lrintf(0.5f / 9.80665f * 8192.0f));
    assert_int_equal(t.gyro[2], (int)lrintf(-0.3f * 57.2957795f * 65.5f));
    assert_int_equal(t.bus_mv, 7200);
    assert_int_equal(t.current_0p1ma, 15000);
    assert_int_equal(t.power_mw, 15000 * 1800 / 5000 * 2);
    assert_true(abs((int)t.freq_mhz - 2000) <= 2);
    assert_true(abs((int)t.amp_cdeg - 2500) <= 2);
    assert_true(abs((int)t.bias_cdeg - 300) <= 2);
    /* setpoints are the joint angles: within the amplitude around the bias */
    for (int j = 0; j < 3; j++) {
        assert_true(t.setpoint_cdeg[j] >= 300 - 2502 && t.setpoint_cdeg[j] <= 300 + 2502);
    }
    assert_int_equal(t.state, PDFS_STATE_IDLE);
    assert_int_equal(t.flags & PDFS_FLAG_TRIAL, 0);
}

static void test_link_budget(void **state)
{
    (void)state;
    /* an open-loop trial at 5 Hz (CYCLE frames at their highest rate) with 20 Hz fixes */
    uint8_t p[20];
    h_start(p, PDFS_MODE_OPEN_LOOP, 1000, 0, 60000, 5000, 2000, 0);
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    for (int i = 0; i < 20; i++) { /* 1 s to reach the gait; the fixes are host traffic */
        h_send_posfix(0.0, 0.0, 0.0);
        h_run_ms(50);
    }
    const uint64_t b0 = H.wire_bytes;
    const size_t mark = H.n;
    for (int i = 0; i < 100; i++) {
        h_send_posfix(0.0, 0.0, 0.0);
        h_run_ms(50);
    }
    const double bytes_per_s = (double)(H.wire_bytes - b0) / 5.0;
    const double capacity = 115200.0 / 10.0; /* 8N1 */
    print_message("link use: %.0f B/s of %.0f (%.1f %%), %zu telemetry, %zu cycle frames\n",
                  bytes_per_s, capacity, 100.0 * bytes_per_s / capacity,
                  h_count(PDFS_MSG_TELEMETRY, mark), h_count(PDFS_MSG_CYCLE, mark));
    assert_true(bytes_per_s <= 0.60 * capacity);
    assert_true(h_count(PDFS_MSG_CYCLE, mark) >= 24);
    assert_int_equal(h_last_telemetry().tel_dropped, 0);
}

static void test_tx_drops_whole_frames(void **state)
{
    (void)state;
    /* HELLO (7 wire bytes) asks for INFO (79): a HELLO flood outruns the TX line */
    uint8_t flood[7 * 200];
    size_t n = 0;
    for (int i = 0; i < 200; i++) {
        uint8_t body[5] = {PDFS_PROTO_VERSION, PDFS_MSG_HELLO, (uint8_t)(H.seq++), 0, 0};
        const uint16_t crc = pdfs_crc16_ccitt(body, 3);
        body[3] = (uint8_t)crc;
        body[4] = (uint8_t)(crc >> 8);
        n += pdfs_cobs_encode(body, 5, flood + n, sizeof flood - n);
        flood[n++] = 0;
    }
    const pdfs_msg_info_t before = h_hello();
    const size_t mark = H.n;
    const uint32_t crc_err0 = H.dec.stats.crc_errors, fr_err0 = H.dec.stats.framing_errors;
    const uint16_t d0 = h_last_telemetry().tel_dropped;
    h_send_wire(flood, n);
    h_run_ms(500);
    /* the host side received only whole, valid frames */
    assert_int_equal(H.dec.stats.crc_errors, crc_err0);
    assert_int_equal(H.dec.stats.framing_errors, fr_err0);
    const pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_true(t.tel_dropped > d0);
    const size_t infos = h_count(PDFS_MSG_INFO, mark);
    assert_true(infos < 200);
    /* every frame the firmware dropped is counted, by kind: the telemetry frames missing
     * (tel_seq gaps) are exactly the growth of tel_dropped, the replies missing are the
     * growth of INFO's reply drop counter */
    size_t n_tel;
    uint32_t tel_gaps;
    check_stream(mark, &n_tel, &tel_gaps);
    assert_true(tel_gaps > 0u);
    assert_int_equal(tel_gaps, (size_t)(t.tel_dropped - d0));
    const size_t end = H.n;
    const pdfs_msg_info_t after = h_hello();
    assert_int_equal(200u - infos, after.tx_dropped[PDFS_LINK_TX_REPLY] - before.tx_dropped[PDFS_LINK_TX_REPLY]);
    assert_true(after.tx_dropped[PDFS_LINK_TX_TELEMETRY] >= t.tel_dropped);
    assert_int_equal(after.tx_dropped[PDFS_LINK_TX_EVENT], 0);
    assert_int_equal(after.tx_dropped[PDFS_LINK_TX_CYCLE], 0);
    /* device frame numbering has no gaps: drops never consume a seq */
    for (size_t i = mark + 1; i < end; i++) {
        assert_int_equal(H.frames[i].seq, (uint8_t)(H.frames[i - 1].seq + 1u));
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_100hz_from_timer, setup, teardown),
        cmocka_unit_test_setup_teardown(test_rate_independent_of_loop_speed, setup, teardown),
        cmocka_unit_test_setup_teardown(test_content_follows_state, setup, teardown),
        cmocka_unit_test_setup_teardown(test_link_budget, setup, teardown),
        cmocka_unit_test_setup_teardown(test_tx_drops_whole_frames, setup, teardown),
    };
    return cmocka_run_group_tests_name("telemetry", tests, NULL, NULL);
}
