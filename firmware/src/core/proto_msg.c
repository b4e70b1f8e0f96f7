/* Protocol v1 payload encoders and decoders (docs/protocol.md); see pdfs/proto.h. */
#include "pdfs/proto.h"

#include <string.h>

float pdfs_msg_rd_f32(const uint8_t *p)
{
    const uint32_t u = pdfs_msg_rd_u32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

void pdfs_msg_wr_f32(uint8_t *p, float v)
{
    uint32_t u;
    memcpy(&u, &v, sizeof u);
    pdfs_msg_wr_u32(p, u);
}

int pdfs_msg_decode_gait(const uint8_t *p, size_t n, pdfs_msg_gait_t *m)
{
    if (n != PDFS_LEN_SET_GAIT) {
        return PDFS_E_BAD_LENGTH;
    }
    m->freq_mhz = pdfs_msg_rd_u16(p);
    m->amp_cdeg = pdfs_msg_rd_u16(p + 2);
    m->bias_cdeg = pdfs_msg_rd_i16(p + 4);
    return 0;
}

int pdfs_msg_decode_set_action(const uint8_t *p, size_t n, pdfs_msg_set_action_t *m)
{
    if (n != PDFS_LEN_SET_ACTION) {
        return PDFS_E_BAD_LENGTH;
    }
    for (int i = 0; i < 3; i++) {
        m->action[i] = pdfs_msg_rd_i16(p + 2 * i);
    }
    return 0;
}

int pdfs_msg_decode_start_trial(const uint8_t *p, size_t n, pdfs_msg_start_trial_t *m)
{
    if (n != PDFS_LEN_START_TRIAL) {
        return PDFS_E_BAD_LENGTH;
    }
    m->mode = p[0];
    m->flags = p[1];
    m->target_x_mm = pdfs_msg_rd_i32(p + 2);
    m->target_y_mm = pdfs_msg_rd_i32(p + 6);
    m->horizon_ms = pdfs_msg_rd_u32(p + 10);
    m->gait.freq_mhz = pdfs_msg_rd_u16(p + 14);
    m->gait.amp_cdeg = pdfs_msg_rd_u16(p + 16);
    m->gait.bias_cdeg = pdfs_msg_rd_i16(p + 18);
    return 0;
}

int pdfs_msg_decode_pos_fix(const uint8_t *p, size_t n, pdfs_msg_pos_fix_t *m)
{
    if (n != PDFS_LEN_POS_FIX) {
        return PDFS_E_BAD_LENGTH;
    }
    m->x_0p1mm = pdfs_msg_rd_i32(p);
    m->y_0p1mm = pdfs_msg_rd_i32(p + 4);
    m->yaw_1e4rad = pdfs_msg_rd_i16(p + 8);
    m->age_ms = pdfs_msg_rd_u16(p + 10);
    return 0;
}

int pdfs_msg_decode_param_set(const uint8_t *p, size_t n, pdfs_msg_param_set_t *m)
{
    if (n != PDFS_LEN_PARAM_SET) {
        return PDFS_E_BAD_LENGTH;
    }
    m->id = pdfs_msg_rd_u16(p);
    m->value = pdfs_msg_rd_f32(p + 2);
    return 0;
}

int pdfs_msg_decode_policy_begin(const uint8_t *p, size_t n, pdfs_msg_policy_begin_t *m)
{
    if (n != PDFS_LEN_POLICY_BEGIN) {
        return PDFS_E_BAD_LENGTH;
    }
    m->size = pdfs_msg_rd_u32(p);
    m->crc32 = pdfs_msg_rd_u32(p + 4);
    return 0;
}

size_t pdfs_msg_encode_ack(uint8_t *p, uint8_t type, uint8_t seq)
{
    p[0] = type;
    p[1] = seq;
    return PDFS_LEN_ACK;
}

size_t pdfs_msg_encode_nack(uint8_t *p, const pdfs_msg_nack_t *m)
{
    p[0] = m->type;
    p[1] = m->seq;
    p[2] = m->error;
    p[3] = 0;
    pdfs_msg_wr_u16(p + 4, m->detail);
    return PDFS_LEN_NACK;
}

size_t pdfs_msg_encode_info(uint8_t *p, const pdfs_msg_info_t *m)
{
    p[0] = m->req_type;
    p[1] = m->req_seq;
    p[2] = m->proto_version;
    p[3] = m->fw_major;
    p[4] = m->fw_minor;
    p[5] = m->fw_patch;
    p[6] = m->reset_reason;
    p[7] = m->state;
    memcpy(p + 8, m->build_id, 16);
    memcpy(p + 24, m->spec_id, 8);
    memcpy(p + 32, m->policy_hash, 8);
    pdfs_msg_wr_u32(p + 40, m->policy_crc32);
    p[44] = m->policy_source;
    p[45] = m->n_layers;
    for (int i = 0; i < 4; i++) {
        pdfs_msg_wr_u16(p + 46 + 2 * i, m->dims[i]);
    }
    pdfs_msg_wr_u32(p + 54, m->baud);
    pdfs_msg_wr_u16(p + 58, m->telemetry_hz);
    pdfs_msg_wr_u16(p + 60, m->accel_lsb_per_g);
    pdfs_msg_wr_u16(p + 62, m->gyro_lsb_per_dps_x10);
    pdfs_msg_wr_u32(p + 64, m->uptime_ms);
    pdfs_msg_wr_u16(p + 68, m->max_policy_bytes);
    p[70] = 0;
    p[71] = 0;
    for (int i = 0; i < 4; i++) {
        pdfs_msg_wr_u32(p + 72 + 4 * i, m->tx_dropped[i]);
    }
    pdfs_msg_wr_u32(p + 88, m->rx_crc_errors);
    pdfs_msg_wr_u32(p + 92, m->rx_framing_errors);
    pdfs_msg_wr_u32(p + 96, m->rx_seq_gaps);
    pdfs_msg_wr_u32(p + 100, m->rx_seq_behind);
    pdfs_msg_wr_u32(p + 104, m->rx_retries);
    pdfs_msg_wr_u32(p + 108, m->rx_overflow_bytes);
    return PDFS_LEN_INFO;
}

int pdfs_msg_decode_info(const uint8_t *p, size_t n, pdfs_msg_info_t *m)
{
    if (n != PDFS_LEN_INFO) {
        return PDFS_E_BAD_LENGTH;
    }
    m->req_type = p[0];
    m->req_seq = p[1];
    m->proto_version = p[2];
    m->fw_major = p[3];
    m->fw_minor = p[4];
    m->fw_patch = p[5];
    m->reset_reason = p[6];
    m->state = p[7];
    memcpy(m->build_id, p + 8, 16);
    memcpy(m->spec_id, p + 24, 8);
    memcpy(m->policy_hash, p + 32, 8);
    m->policy_crc32 = pdfs_msg_rd_u32(p + 40);
    m->policy_source = p[44];
    m->n_layers = p[45];
    for (int i = 0; i < 4; i++) {
        m->dims[i] = pdfs_msg_rd_u16(p + 46 + 2 * i);
    }
    m->baud = pdfs_msg_rd_u32(p + 54);
    m->telemetry_hz = pdfs_msg_rd_u16(p + 58);
    m->accel_lsb_per_g = pdfs_msg_rd_u16(p + 60);
    m->gyro_lsb_per_dps_x10 = pdfs_msg_rd_u16(p + 62);
    m->uptime_ms = pdfs_msg_rd_u32(p + 64);
    m->max_policy_bytes = pdfs_msg_rd_u16(p + 68);
    for (int i = 0; i < 4; i++) {
        m->tx_dropped[i] = pdfs_msg_rd_u32(p + 72 + 4 * i);
    }
    m->rx_crc_errors = pdfs_msg_rd_u32(p + 88);
    m->rx_framing_errors = pdfs_msg_rd_u32(p + 92);
    m->rx_seq_gaps = pdfs_msg_rd_u32(p + 96);
    m->rx_seq_behind = pdfs_msg_rd_u32(p + 100);
    m->rx_retries = pdfs_msg_rd_u32(p + 104);
    m->rx_overflow_bytes = pdfs_msg_rd_u32(p + 108);
    return 0;
}

size_t pdfs_msg_encode_telemetry(uint8_t *p, const pdfs_msg_telemetry_t *m)
{
    pdfs_msg_wr_u32(p, m->t_us);
    pdfs_msg_wr_u32(p + 4, m->tel_seq);
    for (int i = 0; i < 3; i++) {
        pdfs_msg_wr_i16(p + 8 + 2 * i, m->accel[i]);
        pdfs_msg_wr_i16(p + 14 + 2 * i, m->gyro[i]);
        pdfs_msg_wr_i16(p + 26 + 2 * i, m->setpoint_cdeg[i]);
        p[38 + i] = (uint8_t)m->action[i];
    }
    pdfs_msg_wr_u16(p + 20, m->bus_mv);
    pdfs_msg_wr_i16(p + 22, m->current_0p1ma);
    pdfs_msg_wr_u16(p + 24, m->power_mw);
    pdfs_msg_wr_u16(p + 32, m->freq_mhz);
    pdfs_msg_wr_u16(p + 34, m->amp_cdeg);
    pdfs_msg_wr_i16(p + 36, m->bias_cdeg);
    p[41] = m->state;
    pdfs_msg_wr_u16(p + 42, m->flags);
    pdfs_msg_wr_u16(p + 44, m->tel_dropped);
    pdfs_msg_wr_u16(p + 46, m->cycle);
    return PDFS_LEN_TELEMETRY;
}

int pdfs_msg_decode_telemetry(const uint8_t *p, size_t n, pdfs_msg_telemetry_t *m)
{
    if (n != PDFS_LEN_TELEMETRY) {
        return PDFS_E_BAD_LENGTH;
    }
    m->t_us = pdfs_msg_rd_u32(p);
    m->tel_seq = pdfs_msg_rd_u32(p + 4);
    for (int i = 0; i < 3; i++) {
        m->accel[i] = pdfs_msg_rd_i16(p + 8 + 2 * i);
        m->gyro[i] = pdfs_msg_rd_i16(p + 14 + 2 * i);
        m->setpoint_cdeg[i] = pdfs_msg_rd_i16(p + 26 + 2 * i);
        m->action[i] = (int8_t)p[38 + i];
    }
    m->bus_mv = pdfs_msg_rd_u16(p + 20);
    m->current_0p1ma = pdfs_msg_rd_i16(p + 22);
    m->power_mw = pdfs_msg_rd_u16(p + 24);
    m->freq_mhz = pdfs_msg_rd_u16(p + 32);
    m->amp_cdeg = pdfs_msg_rd_u16(p + 34);
    m->bias_cdeg = pdfs_msg_rd_i16(p + 36);
    m->state = p[41];
    m->flags = pdfs_msg_rd_u16(p + 42);
    m->tel_dropped = pdfs_msg_rd_u16(p + 44);
    m->cycle = pdfs_msg_rd_u16(p + 46);
    return 0;
}

size_t pdfs_msg_encode_param_value(uint8_t *p, const pdfs_msg_param_value_t *m)
{
    p[0] = m->req_type;
    p[1] = m->req_seq;
    pdfs_msg_wr_u16(p + 2, m->id);
    pdfs_msg_wr_f32(p + 4, m->value);
    pdfs_msg_wr_f32(p + 8, m->min);
    pdfs_msg_wr_f32(p + 12, m->max);
    return PDFS_LEN_PARAM_VALUE;
}

size_t pdfs_msg_encode_event(uint8_t *p, const pdfs_msg_event_t *m)
{
    pdfs_msg_wr_u32(p, m->t_us);
    p[4] = m->code;
    p[5] = 0;
    pdfs_msg_wr_i32(p + 6, m->value);
    return PDFS_LEN_EVENT;
}

size_t pdfs_msg_encode_cycle(uint8_t *p, const pdfs_msg_cycle_t *m)
{
    pdfs_msg_wr_u32(p, m->t_us);
    pdfs_msg_wr_u16(p + 4, m->cycle);
    p[6] = m->decided_by;
    p[7] = 0;
    for (int i = 0; i < 12; i++) {
        pdfs_msg_wr_f32(p + 8 + 4 * i, m->obs[i]);
    }
    for (int i = 0; i < 3; i++) {
        pdfs_msg_wr_i16(p + 56 + 2 * i, m->action[i]);
    }
    pdfs_msg_wr_u16(p + 62, m->freq_mhz);
    pdfs_msg_wr_u16(p + 64, m->amp_cdeg);
    pdfs_msg_wr_i16(p + 66, m->bias_cdeg);
    return PDFS_LEN_CYCLE;
}
