/*
 * Protocol v1 payloads against the shared vectors: every device -> host message encoded
 * from its fields gives the vector's payload and wire bytes; every host -> device payload
 * decodes to the vector's fields; wrong lengths are refused.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "pdfs/frame.h"
#include "pdfs/health.h"
#include "pdfs/proto.h"
#include "../vectors/protocol_vectors.h"

static void check_encoded(const pv_frame_t *v, const uint8_t *p, size_t n)
{
    if (n != v->payload_len || memcmp(p, v->payload, n) != 0) {
        print_error("vector %s: encoded payload differs\n", v->name);
    }
    assert_int_equal(n, v->payload_len);
    assert_memory_equal(p, v->payload, n);
    uint8_t wire[PDFS_FRAME_MAX_WIRE];
    const size_t w = pdfs_frame_encode(v->type, v->seq, p, n, wire, sizeof wire);
    assert_int_equal(w, v->wire_len);
    assert_memory_equal(wire, v->wire, w);
}

static void test_device_messages_encode(void **state)
{
    (void)state;
    int seen = 0;
    for (size_t i = 0; i < PV_N_FRAMES; i++) {
        const pv_frame_t *v = &pv_frames[i];
        uint8_t p[PDFS_FRAME_MAX_PAYLOAD];
        size_t n;
        switch (v->kind) {
        case PV_ACK:
            n = pdfs_msg_encode_ack(p, v->u.ack.type, v->u.ack.seq);
            break;
        case PV_NACK:
            n = pdfs_msg_encode_nack(p, &v->u.nack);
            break;
        case PV_INFO:
            n = pdfs_msg_encode_info(p, &v->u.info);
            break;
        case PV_TELEMETRY:
            n = pdfs_msg_encode_telemetry(p, &v->u.telemetry);
            break;
        case PV_PARAM_VALUE:
            n = pdfs_msg_encode_param_value(p, &v->u.param_value);
            break;
        case PV_EVENT:
            n = pdfs_msg_encode_event(p, &v->u.event);
            break;
        case PV_HEALTH:
            n = pdfs_msg_encode_health(p, &v->u.health);
            break;
        case PV_CYCLE:
            n = pdfs_msg_encode_cycle(p, &v->u.cycle);
            break;
        default:
            continue;
        }
        check_encoded(v, p, n);
        seen++;
    }
    assert_true(seen >= 8); /* every device -> host type is in the vectors */
}

static void test_device_messages_decode_roundtrip(void **state)
{
    (void)state;
    for (size_t i = 0; i < PV_N_FRAMES; i++) {
        const pv_frame_t *v = &pv_frames[i];
        uint8_t p[PDFS_FRAME_MAX_PAYLOAD];
        if (v->kind == PV_TELEMETRY) {
            pdfs_msg_telemetry_t t;
            assert_int_equal(pdfs_msg_decode_telemetry(v->payload, v->payload_len, &t), 0);
            check_encoded(v, p, pdfs_msg_encode_telemetry(p, &t));
            assert_int_equal(t.tel_seq, v->u.telemetry.tel_seq);
            assert_int_equal(t.flags, v->u.telemetry.flags);
            assert_int_equal(pdfs_msg_decode_telemetry(v->payload, v->payload_len - 1u, &t),
                             PDFS_E_BAD_LENGTH);
        } else if (v->kind == PV_INFO) {
            pdfs_msg_info_t m;
            assert_int_equal(pdfs_msg_decode_info(v->payload, v->payload_len, &m), 0);
            check_encoded(v, p, pdfs_msg_encode_info(p, &m));
            assert_string_equal(m.spec_id, v->u.info.spec_id);
        } else if (v->kind == PV_HEALTH) {
            pdfs_msg_health_t h;
            assert_int_equal(pdfs_msg_decode_health(v->payload, v->payload_len, &h), 0);
            check_encoded(v, p, pdfs_msg_encode_health(p, &h));
            assert_memory_equal(h.target, v->u.health.target, sizeof h.target);
            assert_int_equal(h.fault_bfar, v->u.health.fault_bfar);
            assert_int_equal(pdfs_msg_decode_health(v->payload, v->payload_len - 1u, &h),
                             PDFS_E_BAD_LENGTH);
        }
    }
}

static void test_host_messages_decode(void **state)
{
    (void)state;
    int seen = 0;
    for (size_t i = 0; i < PV_N_FRAMES; i++) {
        const pv_frame_t *v = &pv_frames[i];
        const uint8_t *p = v->payload;
        const size_t n = v->payload_len;
        switch (v->kind) {
        case PV_GAIT: {
            pdfs_msg_gait_t m;
            assert_int_equal(pdfs_msg_decode_gait(p, n, &m), 0);
            assert_int_equal(m.freq_mhz, v->u.gait.freq_mhz);
            assert_int_equal(m.amp_cdeg, v->u.gait.amp_cdeg);
            assert_int_equal(m.bias_cdeg, v->u.gait.bias_cdeg);
            assert_int_equal(pdfs_msg_decode_gait(p, n + 1u, &m), PDFS_E_BAD_LENGTH);
            break;
        }
        case PV_SET_ACTION: {
            pdfs_msg_set_action_t m;
            assert_int_equal(pdfs_msg_decode_set_action(p, n, &m), 0);
            for (int k = 0; k < 3; k++) {
                assert_int_equal(m.action[k], v->u.set_action.action[k]);
            }
            assert_int_equal(pdfs_msg_decode_set_action(p, n - 1u, &m), PDFS_E_BAD_LENGTH);
            break;
        }
        case PV_START_TRIAL: {
            pdfs_msg_start_trial_t m;
            const pdfs_msg_start_trial_t *e = &v->u.start_trial;
            assert_int_equal(pdfs_msg_decode_start_trial(p, n, &m), 0);
            assert_int_equal(m.mode, e->mode);
            assert_int_equal(m.flags, e->flags);
            assert_int_equal(m.target_x_mm, e->target_x_mm);
            assert_int_equal(m.target_y_mm, e->target_y_mm);
            assert_int_equal(m.horizon_ms, e->horizon_ms);
            assert_int_equal(m.gait.freq_mhz, e->gait.freq_mhz);
            assert_int_equal(m.gait.amp_cdeg, e->gait.amp_cdeg);
            assert_int_equal(m.gait.bias_cdeg, e->gait.bias_cdeg);
            assert_int_equal(pdfs_msg_decode_start_trial(p, n - 1u, &m), PDFS_E_BAD_LENGTH);
            break;
        }
        case PV_STOP:
            assert_int_equal(n, PDFS_LEN_STOP);
            assert_int_equal(p[0], v->u.stop_reason);
            break;
        case PV_POS_FIX: {
            pdfs_msg_pos_fix_t m;
            assert_int_equal(pdfs_msg_decode_pos_fix(p, n, &m), 0);
            assert_int_equal(m.x_0p1mm, v->u.pos_fix.x_0p1mm);
            assert_int_equal(m.y_0p1mm, v->u.pos_fix.y_0p1mm);
            assert_int_equal(m.yaw_1e4rad, v->u.pos_fix.yaw_1e4rad);
            assert_int_equal(m.age_ms, v->u.pos_fix.age_ms);
            break;
        }
        case PV_PARAM_GET:
            assert_int_equal(n, PDFS_LEN_PARAM_GET);
            assert_int_equal(pdfs_msg_rd_u16(p), v->u.param_id);
            break;
        case PV_PARAM_SET: {
            pdfs_msg_param_set_t m;
            assert_int_equal(pdfs_msg_decode_param_set(p, n, &m), 0);
            assert_int_equal(m.id, v->u.param_set.id);
            assert_true(m.value == v->u.param_set.value);
            break;
        }
        case PV_POLICY_BEGIN: {
            pdfs_msg_policy_begin_t m;
            assert_int_equal(pdfs_msg_decode_policy_begin(p, n, &m), 0);
            assert_int_equal(m.size, v->u.policy_begin.size);
            assert_int_equal(m.crc32, v->u.policy_begin.crc32);
            break;
        }
        case PV_POLICY_CHUNK:
            assert_int_equal(n, 4u + v->u.chunk.data_len);
            assert_int_equal(pdfs_msg_rd_u32(p), v->u.chunk.offset);
            assert_memory_equal(p + 4, pv_chunk_data(i), v->u.chunk.data_len);
            break;
        case PV_EMPTY:
            assert_int_equal(n, 0);
            break;
        default:
            continue;
        }
        seen++;
    }
    assert_true(seen >= 14); /* all 14 host -> device types */
}

static void test_float_fields_little_endian(void **state)
{
    (void)state;
    uint8_t p[4];
    pdfs_msg_wr_f32(p, 1.0f);
    assert_int_equal(p[0], 0x00);
    assert_int_equal(p[3], 0x3F);
    assert_true(pdfs_msg_rd_f32(p) == 1.0f);
    pdfs_msg_wr_i32(p, -2);
    assert_int_equal(pdfs_msg_rd_i32(p), -2);
    assert_int_equal(p[0], 0xFE);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_device_messages_encode),
        cmocka_unit_test(test_device_messages_decode_roundtrip),
        cmocka_unit_test(test_host_messages_decode),
        cmocka_unit_test(test_float_fields_little_endian),
    };
    return cmocka_run_group_tests_name("proto", tests, NULL, NULL);
}
