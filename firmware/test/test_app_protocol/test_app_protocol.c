/*
 * The whole firmware on the simulation HAL, driven over its UART like the host does:
 * HELLO/INFO, PING, SET_GAIT, START_TRIAL, PARAM_GET/SET, REBOOT; every NACK path with
 * its error code and field index, and that a refused command changes nothing; the shared
 * vectors' bad frames answered with the NACK they name; retries (the same frame again)
 * answered without a second effect; the board's link counters in INFO; the order of checks.
 */
#include "../helpers/sim_harness.h"

#include <math.h>
#include <stdlib.h>

#include "pdfs/policy.h"

#include "../vectors/protocol_vectors.h"

static int setup(void **state)
{
    (void)state;
    h_boot();
    return 0;
}

static void test_boot_events(void **state)
{
    (void)state;
    const long boot = h_find(PDFS_MSG_EVENT, PDFS_EVT_BOOT, 0);
    assert_true(boot >= 0);
    assert_int_equal(pdfs_msg_rd_i32(H.frames[boot].payload + 6), 0); /* power-on */
    const long pol = h_find(PDFS_MSG_EVENT, PDFS_EVT_POLICY_ACTIVE, 0);
    assert_true(pol >= 0);
    assert_int_equal(pdfs_msg_rd_i32(H.frames[pol].payload + 6), 0); /* compiled-in */
}

static void test_hello_info(void **state)
{
    (void)state;
    h_run_ms(500);
    const pdfs_msg_info_t info = h_hello();
    assert_int_equal(info.req_type, PDFS_MSG_HELLO);
    assert_int_equal(info.proto_version, PDFS_PROTO_VERSION);
    assert_int_equal(info.fw_major, 1);
    assert_int_equal(info.reset_reason, 0);
    assert_int_equal(info.state, PDFS_STATE_IDLE);
    assert_string_equal(info.build_id, "dev-sim");
    assert_string_equal(info.spec_id, "obs_v1");
    assert_int_equal(info.policy_source, 0);
    assert_int_equal(info.n_layers, 3);
    assert_int_equal(info.dims[0], 12);
    assert_int_equal(info.dims[1], 64);
    assert_int_equal(info.dims[2], 64);
    assert_int_equal(info.dims[3], 3);
    assert_int_equal(info.baud, 115200);
    assert_int_equal(info.telemetry_hz, 100);
    assert_int_equal(info.accel_lsb_per_g, 8192);
    assert_int_equal(info.gyro_lsb_per_dps_x10, 655);
    assert_int_equal(info.max_policy_bytes, 16384);
    assert_true(info.uptime_ms >= 500 && info.uptime_ms <= 600);
    /* the active policy's identity: the compiled-in blob's own CRC field */
    const uint32_t n = pdfs_policy_default_blob_len;
    assert_int_equal(info.policy_crc32, pdfs_msg_rd_u32(pdfs_policy_default_blob + n - 4u));
    assert_memory_equal(info.policy_hash, pdfs_policy_default_blob + 24, 8);
}

static void test_ping_echoes(void **state)
{
    (void)state;
    for (int i = 0; i < 3; i++) {
        const pdfs_frame_t *r = h_request(PDFS_MSG_PING, NULL, 0);
        assert_int_equal(r->type, PDFS_MSG_ACK);
        assert_int_equal(r->payload[0], PDFS_MSG_PING);
        assert_int_equal(r->payload[1], (uint8_t)(H.seq - 1u));
    }
}

static void test_set_gait_ranges(void **state)
{
    (void)state;
    uint8_t p[6];
    const pdfs_cpg_t before = g_pdfs_app.ctl.cpg;
    h_gait(p, 999, 2000, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_SET_GAIT, p, 6, 4), 0);
    h_gait(p, 5001, 2000, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_SET_GAIT, p, 6, 4), 0);
    h_gait(p, 3000, 999, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_SET_GAIT, p, 6, 4), 1);
    h_gait(p, 3000, 3001, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_SET_GAIT, p, 6, 4), 1);
    h_gait(p, 3000, 2000, -1001);
    assert_int_equal(h_expect_nack(PDFS_MSG_SET_GAIT, p, 6, 4), 2);
    h_gait(p, 3000, 2000, 1001);
    assert_int_equal(h_expect_nack(PDFS_MSG_SET_GAIT, p, 6, 4), 2);
    (void)h_expect_nack(PDFS_MSG_SET_GAIT, p, 5, 3); /* bad length */
    /* no effect: the CPG's targets did not move */
    assert_true(g_pdfs_app.ctl.cpg.tgt_nu == before.tgt_nu && g_pdfs_app.ctl.cpg.tgt_r == before.tgt_r);
    h_gait(p, 2500, 2000, -500);
    h_expect_ack(PDFS_MSG_SET_GAIT, p, 6);
    assert_true(fabsf(g_pdfs_app.ctl.cpg.tgt_nu - 2.5f) < 1e-6f);
    /* the servos move: at 1 s the gait has converged and pulses swing around the centre */
    uint16_t lo = 9999, hi = 0;
    h_run_ms_host_alive(1000);
    for (int k = 0; k < 500; k++) {
        if (k % 100 == 0) {
            (void)h_send(PDFS_MSG_PING, NULL, 0); /* the host stays alive */
        }
        uint16_t us[3];
        h_run_ms(1);
        pdfs_sim_servo_us(us);
        lo = us[0] < lo ? us[0] : lo;
        hi = us[0] > hi ? us[0] : hi;
    }
    /* +-20 deg around a -5 deg bias at 10.3 us/deg: 1243 .. 1655 us */
    assert_true(abs((int)lo - 1243) <= 3 && abs((int)hi - 1655) <= 3);
    const pdfs_msg_telemetry_t t = h_last_telemetry();
    assert_true(abs((int)t.freq_mhz - 2500) <= 2 && abs((int)t.amp_cdeg - 2000) <= 2);
    assert_true(abs((int)t.bias_cdeg + 500) <= 2);
}

static void test_generic_nacks(void **state)
{
    (void)state;
    (void)h_expect_nack(0x3F, NULL, 0, 2);               /* unknown type */
    (void)h_expect_nack(0x20, NULL, 0, 2);
    (void)h_expect_nack(PDFS_MSG_HELLO, "x", 1, 3);      /* bad length */
    (void)h_expect_nack(PDFS_MSG_PING, "xy", 2, 3);
    (void)h_expect_nack(PDFS_MSG_POLICY_COMMIT, "x", 1, 3);
    /* another protocol version (the old one, a future one): E_PROTO_VERSION, its detail the
     * version the board speaks; checked before the type */
    static const uint8_t other_versions[] = {1u, 3u};
    for (unsigned i = 0; i < sizeof other_versions; i++) {
        const uint8_t seq = h_send_v(other_versions[i], 0x3F, NULL, 0);
        const pdfs_frame_t *r = h_wait_reply(0x3F, seq, 100);
        assert_non_null(r);
        assert_int_equal(r->type, PDFS_MSG_NACK);
        assert_int_equal(r->payload[2], 18);
        assert_int_equal(pdfs_msg_rd_u16(r->payload + 4), PDFS_PROTO_VERSION);
    }
    /* a device-to-host type sent to the device is not a type it takes, whatever its length */
    (void)h_expect_nack(PDFS_MSG_INFO, NULL, 0, 2);
    uint8_t a[6] = {0};
    (void)h_expect_nack(PDFS_MSG_SET_ACTION, a, 6, 5);   /* no host-mode trial */
    pdfs_msg_wr_i16(a, 10001);
    assert_int_equal(h_expect_nack(PDFS_MSG_SET_ACTION, a, 6, 4), 0);
}

static void test_pos_fix_has_no_reply(void **state)
{
    (void)state;
    uint8_t p[12];
    h_posfix(p, 1.0, 2.0, 0.5, 10);
    const size_t mark = H.n;
    const uint8_t seq = h_send(PDFS_MSG_POS_FIX, p, 12);
    assert_null(h_wait_reply(PDFS_MSG_POS_FIX, seq, 50));
    assert_true(h_count(PDFS_MSG_ACK, mark) == 0 && h_count(PDFS_MSG_NACK, mark) == 0);
    assert_true(g_pdfs_app.ctl.obs.has_fix);
    assert_true(fabsf(g_pdfs_app.ctl.obs.fix.x - 1.0f) < 1e-6f);
    assert_true(fabsf(g_pdfs_app.ctl.obs.fix.yaw - 0.5f) < 1e-6f);
}

static void test_start_trial_checks(void **state)
{
    (void)state;
    uint8_t p[20];
    h_start(p, 3, 0, 0, 5000, 3000, 2000, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 4), 0);
    h_start(p, 0, 0, 0, 5000, 3000, 2000, 0);
    p[1] = 1;
    assert_int_equal(h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 4), 1);
    h_start(p, 0, 0, 0, 999, 3000, 2000, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 4), 4);
    h_start(p, 0, 0, 0, 120001, 3000, 2000, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 4), 4);
    h_start(p, 0, 0, 0, 5000, 6000, 2000, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 4), 5);
    h_start(p, 0, 0, 0, 5000, 3000, 500, 0);
    assert_int_equal(h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 4), 6);
    h_start(p, 0, 0, 0, 5000, 3000, 2000, 2000);
    assert_int_equal(h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 4), 7);
    (void)h_expect_nack(PDFS_MSG_START_TRIAL, p, 19, 3);
    assert_int_equal(g_pdfs_app.ctl.state, PDFS_STATE_IDLE); /* nothing started */
    /* the gait fields are ignored outside open loop */
    h_start(p, 2, 1000, 0, 5000, 0, 0, 0);
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    assert_int_equal(g_pdfs_app.ctl.state, PDFS_STATE_TRIAL);
    (void)h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 5); /* already running */
    uint8_t g[6];
    h_gait(g, 3000, 2000, 0);
    (void)h_expect_nack(PDFS_MSG_SET_GAIT, g, 6, 5);     /* onboard trial */
    uint8_t ps[6];
    pdfs_msg_wr_u16(ps, PDFS_PARAM_JOINT_LIMIT_DEG);
    pdfs_msg_wr_f32(ps + 2, 30.0f);
    (void)h_expect_nack(PDFS_MSG_PARAM_SET, ps, 6, 5);
    uint8_t pb[8];
    pdfs_msg_wr_u32(pb, 1000);
    pdfs_msg_wr_u32(pb + 4, 0);
    (void)h_expect_nack(PDFS_MSG_POLICY_BEGIN, pb, 8, 5);
    (void)h_expect_nack(PDFS_MSG_POLICY_REVERT, NULL, 0, 5);
    uint8_t stop = 0;
    h_expect_ack(PDFS_MSG_STOP, &stop, 1);
    h_run_ms(400);
    assert_int_equal(g_pdfs_app.ctl.state, PDFS_STATE_IDLE);
    h_expect_ack(PDFS_MSG_STOP, &stop, 1); /* also when idle */
}

static void test_params_get_set(void **state)
{
    (void)state;
    uint8_t p[6];
    pdfs_msg_wr_u16(p, PDFS_PARAM_SERVO_US_PER_DEG0);
    const pdfs_frame_t *r = h_request(PDFS_MSG_PARAM_GET, p, 2);
    assert_int_equal(r->type, PDFS_MSG_PARAM_VALUE);
    assert_int_equal(pdfs_msg_rd_u16(r->payload + 2), PDFS_PARAM_SERVO_US_PER_DEG0);
    assert_true(fabsf(pdfs_msg_rd_f32(r->payload + 4) - 10.3f) < 1e-6f);
    assert_true(pdfs_msg_rd_f32(r->payload + 8) == -20.0f && pdfs_msg_rd_f32(r->payload + 12) == 20.0f);
    pdfs_msg_wr_u16(p, 0);
    (void)h_expect_nack(PDFS_MSG_PARAM_GET, p, 2, 6);
    pdfs_msg_wr_u16(p, 20);
    (void)h_expect_nack(PDFS_MSG_PARAM_GET, p, 2, 6);
    (void)h_expect_nack(PDFS_MSG_PARAM_GET, p, 3, 3);

    pdfs_msg_wr_u16(p, PDFS_PARAM_HOST_TIMEOUT_MS);
    pdfs_msg_wr_f32(p + 2, 150.0f);
    (void)h_expect_nack(PDFS_MSG_PARAM_SET, p, 6, 4);
    pdfs_msg_wr_f32(p + 2, NAN);
    (void)h_expect_nack(PDFS_MSG_PARAM_SET, p, 6, 4);
    pdfs_msg_wr_u16(p, 77);
    (void)h_expect_nack(PDFS_MSG_PARAM_SET, p, 6, 6);
    /* the value in force comes back (rounded for integer parameters) */
    pdfs_msg_wr_u16(p, PDFS_PARAM_HOST_TIMEOUT_MS);
    pdfs_msg_wr_f32(p + 2, 1500.4f);
    r = h_request(PDFS_MSG_PARAM_SET, p, 6);
    assert_int_equal(r->type, PDFS_MSG_PARAM_VALUE);
    assert_true(pdfs_msg_rd_f32(r->payload + 4) == 1500.0f);
    assert_true(pdfs_params_value(&g_pdfs_app.ctl.params, PDFS_PARAM_HOST_TIMEOUT_MS) == 1500.0f);
}

static void test_servo_rate_param(void **state)
{
    (void)state;
    uint32_t f0 = pdfs_sim_servo_frame_count();
    h_run_ms(1000);
    assert_true(abs((int)(pdfs_sim_servo_frame_count() - f0) - 200) <= 1); /* default 200 Hz */
    uint8_t p[6];
    pdfs_msg_wr_u16(p, PDFS_PARAM_SERVO_RATE_HZ);
    pdfs_msg_wr_f32(p + 2, 50.0f);
    (void)h_request(PDFS_MSG_PARAM_SET, p, 6);
    h_run_ms(100);
    f0 = pdfs_sim_servo_frame_count();
    h_run_ms(1000);
    assert_true(abs((int)(pdfs_sim_servo_frame_count() - f0) - 50) <= 1);
    pdfs_msg_wr_f32(p + 2, 333.0f);
    (void)h_request(PDFS_MSG_PARAM_SET, p, 6);
    h_run_ms(100); /* the new period starts at the next frame (timer preload) */
    f0 = pdfs_sim_servo_frame_count();
    h_run_ms(1000);
    assert_true(abs((int)(pdfs_sim_servo_frame_count() - f0) - 333) <= 1);
    pdfs_msg_wr_f32(p + 2, 334.0f);
    (void)h_expect_nack(PDFS_MSG_PARAM_SET, p, 6, 4);
}

static void test_vector_bad_frames_nack(void **state)
{
    (void)state;
    int checked = 0;
    for (size_t i = 0; i < PV_N_BAD; i++) {
        const pv_bad_t *b = &pv_bad[i];
        if (b->kind != PV_BAD_NACK || b->n_frames != 1u || b->frames[0].type >= 0x80u) {
            continue; /* device -> host frames are not the device's to answer */
        }
        h_send_wire(b->wire, b->wire_len);
        const pdfs_frame_t *r = h_wait_reply(b->frames[0].type, b->frames[0].seq, 100);
        assert_non_null(r);
        if (r->type != PDFS_MSG_NACK || r->payload[2] != b->nack_error) {
            print_error("%s: got type 0x%02X error %d, want NACK %d\n", b->name, r->type,
                        r->payload[2], b->nack_error);
        }
        assert_int_equal(r->type, PDFS_MSG_NACK);
        assert_int_equal(r->payload[2], b->nack_error);
        checked++;
    }
    assert_true(checked >= 3);
    /* and the bad frames that must not be answered at all */
    for (size_t i = 0; i < PV_N_BAD; i++) {
        if (pv_bad[i].kind == PV_BAD_CRC || pv_bad[i].kind == PV_BAD_FRAMING) {
            const uint32_t crc0 = g_pdfs_app.link.rx.stats.crc_errors;
            const uint32_t fr0 = g_pdfs_app.link.rx.stats.framing_errors;
            h_send_wire(pv_bad[i].wire, pv_bad[i].wire_len);
            h_run_ms(40);
            if (g_pdfs_app.link.rx.stats.crc_errors - crc0 != pv_bad[i].crc_errors ||
                g_pdfs_app.link.rx.stats.framing_errors - fr0 != pv_bad[i].framing_errors) {
                print_error("%s: crc +%u framing +%u\n", pv_bad[i].name,
                            g_pdfs_app.link.rx.stats.crc_errors - crc0,
                            g_pdfs_app.link.rx.stats.framing_errors - fr0);
            }
            assert_int_equal(g_pdfs_app.link.rx.stats.crc_errors - crc0, pv_bad[i].crc_errors);
            assert_int_equal(g_pdfs_app.link.rx.stats.framing_errors - fr0, pv_bad[i].framing_errors);
        }
    }
}

/* send a host frame with a chosen seq (a retry reuses one); returns nothing, see h_wait_reply */
static void send_with_seq(uint8_t seq, uint8_t type, const void *payload, size_t len)
{
    const uint8_t keep = H.seq;
    H.seq = seq;
    (void)h_send(type, payload, len);
    H.seq = keep;
}

static size_t count_replies(uint8_t type, uint8_t seq, size_t from)
{
    size_t n = 0;
    for (size_t i = from; i < H.n; i++) {
        n += (size_t)h_is_reply_to(&H.frames[i], type, seq);
    }
    return n;
}

static void test_retry_answered_without_acting_twice(void **state)
{
    (void)state;
    /* START_TRIAL sent twice with the same seq (the host missed the ACK): one trial, one
     * TRIAL_STARTED, two identical ACKs */
    uint8_t p[20];
    h_start(p, PDFS_MODE_OPEN_LOOP, 1000, 0, 60000, 3000, 2000, 0);
    const size_t mark = H.n;
    const uint8_t seq = h_send(PDFS_MSG_START_TRIAL, p, 20);
    h_run_ms(30);
    h_send_posfix(0.0, 0.0, 0.0); /* host traffic in between: the retry is still one */
    h_run_ms(100);
    send_with_seq(seq, PDFS_MSG_START_TRIAL, p, 20);
    h_run_ms(30);
    assert_int_equal(count_replies(PDFS_MSG_START_TRIAL, seq, mark), 2);
    for (size_t i = mark; i < H.n; i++) {
        if (h_is_reply_to(&H.frames[i], PDFS_MSG_START_TRIAL, seq)) {
            assert_int_equal(H.frames[i].type, PDFS_MSG_ACK); /* not E_STATE */
        }
    }
    const long first = h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_STARTED, mark);
    assert_true(first >= 0);
    assert_true(h_find(PDFS_MSG_EVENT, PDFS_EVT_TRIAL_STARTED, (size_t)first + 1u) < 0);
    /* the same seq with another payload is a new command (refused here: a trial runs) */
    p[0] = PDFS_MODE_HOST;
    send_with_seq(seq, PDFS_MSG_START_TRIAL, p, 20);
    h_run_ms(30);
    size_t nacks = 0;
    for (size_t i = mark; i < H.n; i++) {
        if (h_is_reply_to(&H.frames[i], PDFS_MSG_START_TRIAL, seq) && H.frames[i].type == PDFS_MSG_NACK) {
            assert_int_equal(H.frames[i].payload[2], 5);
            nacks++;
        }
    }
    assert_int_equal(nacks, 1);
    /* a retry after the window (2 s) is a new command too */
    uint8_t stop = 0;
    const uint8_t sseq = h_send(PDFS_MSG_STOP, &stop, 1);
    h_run_ms(2100); /* the gait is stopping: no host timeout to keep away */
    const size_t m3 = H.n;
    send_with_seq(sseq, PDFS_MSG_STOP, &stop, 1);
    h_run_ms(30);
    assert_int_equal(count_replies(PDFS_MSG_STOP, sseq, m3), 1);
    /* INFO counts the retries it answered, and repeats are no seq gaps */
    const pdfs_msg_info_t info = h_hello();
    assert_int_equal(info.rx_retries, 1);
    assert_int_equal(info.rx_seq_gaps, 0);
    assert_int_equal(info.rx_seq_behind, 3);
}

static void test_link_counters_in_info(void **state)
{
    (void)state;
    const pdfs_msg_info_t before = h_hello();
    assert_int_equal(before.rx_crc_errors + before.rx_framing_errors + before.rx_seq_gaps, 0);
    /* a frame with a bad CRC, a COBS error, and 5 host frames skipped by seq */
    uint8_t bad[16];
    uint8_t body[5] = {PDFS_PROTO_VERSION, PDFS_MSG_PING, H.seq, 0, 0};
    const uint16_t crc = (uint16_t)(pdfs_crc16_ccitt(body, 3) ^ 0x0100u);
    body[3] = (uint8_t)crc;
    body[4] = (uint8_t)(crc >> 8);
    size_t n = pdfs_cobs_encode(body, 5, bad, sizeof bad);
    bad[n++] = 0;
    h_send_wire(bad, n);
    static const uint8_t cobs_err[] = {0x09, 0x01, 0x02, 0x00};
    h_send_wire(cobs_err, sizeof cobs_err);
    H.seq = (uint8_t)(H.seq + 5u);
    const pdfs_msg_info_t after = h_hello();
    assert_int_equal(after.rx_crc_errors - before.rx_crc_errors, 1);
    assert_int_equal(after.rx_framing_errors - before.rx_framing_errors, 1);
    assert_int_equal(after.rx_seq_gaps - before.rx_seq_gaps, 5);
    for (unsigned k = 0; k < PDFS_LINK_TX_KINDS; k++) {
        assert_int_equal(after.tx_dropped[k], 0);
    }
}

static void test_values_checked_before_state(void **state)
{
    (void)state;
    uint8_t p[20];
    h_start(p, PDFS_MODE_OPEN_LOOP, 1000, 0, 60000, 3000, 2000, 0);
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    /* in a trial: a bad value is E_RANGE (with its field), a good one E_STATE */
    uint8_t ps[6];
    pdfs_msg_wr_u16(ps, PDFS_PARAM_HOST_TIMEOUT_MS);
    pdfs_msg_wr_f32(ps + 2, 10.0f);
    assert_int_equal(h_expect_nack(PDFS_MSG_PARAM_SET, ps, 6, 4), 1);
    pdfs_msg_wr_f32(ps + 2, 800.0f);
    (void)h_expect_nack(PDFS_MSG_PARAM_SET, ps, 6, 5);
    pdfs_msg_wr_u16(ps, 99);
    (void)h_expect_nack(PDFS_MSG_PARAM_SET, ps, 6, 6);
    h_start(p, PDFS_MODE_OPEN_LOOP, 1000, 0, 500, 3000, 2000, 0); /* horizon too short */
    assert_int_equal(h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 4), 4);
    h_start(p, PDFS_MODE_OPEN_LOOP, 1000, 0, 60000, 3000, 2000, 0);
    (void)h_expect_nack(PDFS_MSG_START_TRIAL, p, 20, 5);
    uint8_t b[8];
    pdfs_msg_wr_u32(b, PDFS_POLICY_MAX_BYTES + 1u);
    pdfs_msg_wr_u32(b + 4, 0);
    (void)h_expect_nack(PDFS_MSG_POLICY_BEGIN, b, 8, 14);
    pdfs_msg_wr_u32(b, 1000u);
    (void)h_expect_nack(PDFS_MSG_POLICY_BEGIN, b, 8, 5);
    (void)h_expect_nack(PDFS_MSG_POLICY_REVERT, NULL, 0, 5);
}

/* The shared exchanges (spec/vectors/protocol_v2.json; the conformance suite plays the same
 * against the emulator): each from a fresh boot, every step answered as the vector says. */
static void test_vector_exchanges(void **state)
{
    (void)state;
    for (size_t i = 0; i < PV_N_EXCHANGES; i++) {
        const pv_exchange_t *ex = &pv_exchanges[i];
        h_boot();
        h_run_ms(20);
        for (size_t k = 0; k < ex->n_steps; k++) {
            const pv_ex_step_t *st = &ex->steps[k];
            pdfs_frame_t req;
            assert_int_equal(pdfs_frame_decode(st->wire, st->wire_len - 1u, &req), 0);
            const size_t mark = H.n;
            h_send_wire(st->wire, st->wire_len);
            const pdfs_frame_t *r = NULL;
            for (uint32_t t = 0; t <= 100u && r == NULL; t++) {
                for (size_t j = mark; j < H.n && r == NULL; j++) {
                    if (h_is_reply_to(&H.frames[j], req.type, req.seq)) {
                        r = &H.frames[j];
                    }
                }
                if (r == NULL) {
                    h_run_ms(1);
                }
            }
            static const uint8_t want_type[] = {PDFS_MSG_ACK, PDFS_MSG_NACK, PDFS_MSG_INFO,
                                                PDFS_MSG_PARAM_VALUE, 0};
            const int ok = st->expect == PV_EX_NONE
                               ? r == NULL
                               : r != NULL && r->type == want_type[st->expect] &&
                                     (st->expect != PV_EX_NACK ||
                                      (r->payload[2] == st->nack_error &&
                                       pdfs_msg_rd_u16(r->payload + 4) == st->nack_detail)) &&
                                     (st->expect != PV_EX_PARAM_VALUE ||
                                      pdfs_msg_rd_f32(r->payload + 4) == st->value);
            if (!ok) {
                print_error("exchange %s (%s), step %zu: expected kind %d (error %u detail %u), got "
                            "type 0x%02X error %d detail %d\n",
                            ex->name, ex->section, k, (int)st->expect, st->nack_error,
                            st->nack_detail, r ? r->type : 0,
                            r && r->type == PDFS_MSG_NACK ? r->payload[2] : -1,
                            r && r->type == PDFS_MSG_NACK ? pdfs_msg_rd_u16(r->payload + 4) : -1);
            }
            assert_true(ok);
        }
    }
}

static void test_reboot(void **state)
{
    (void)state;
    h_expect_ack(PDFS_MSG_REBOOT, NULL, 0);
    h_run_ms(50);
    assert_int_equal(pdfs_sim_reset_count(2), 1);
    const pdfs_msg_info_t info = h_hello();
    assert_int_equal(info.reset_reason, 2);
    assert_true(info.uptime_ms < 200);
    const long boot = h_find(PDFS_MSG_EVENT, PDFS_EVT_BOOT, 0);
    assert_true(boot >= 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_boot_events, setup),
        cmocka_unit_test_setup(test_hello_info, setup),
        cmocka_unit_test_setup(test_ping_echoes, setup),
        cmocka_unit_test_setup(test_set_gait_ranges, setup),
        cmocka_unit_test_setup(test_generic_nacks, setup),
        cmocka_unit_test_setup(test_pos_fix_has_no_reply, setup),
        cmocka_unit_test_setup(test_start_trial_checks, setup),
        cmocka_unit_test_setup(test_params_get_set, setup),
        cmocka_unit_test_setup(test_servo_rate_param, setup),
        cmocka_unit_test_setup(test_vector_bad_frames_nack, setup),
        cmocka_unit_test(test_vector_exchanges),
        cmocka_unit_test_setup(test_retry_answered_without_acting_twice, setup),
        cmocka_unit_test_setup(test_link_counters_in_info, setup),
        cmocka_unit_test_setup(test_values_checked_before_state, setup),
        cmocka_unit_test_setup(test_reboot, setup),
    };
    return cmocka_run_group_tests_name("app_protocol", tests, NULL, NULL);
}
