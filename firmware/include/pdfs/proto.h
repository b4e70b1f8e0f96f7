/*
 * Protocol v2 messages (docs/protocol.md): type ids, payload sizes, and the encoders /
 * decoders of every payload. Payloads are packed little-endian byte by byte (no struct
 * overlays, no alignment assumptions).
 */
#ifndef PDFS_PROTO_H
#define PDFS_PROTO_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pdfs/act_v1.h"
#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

/* host -> device */
enum {
    PDFS_MSG_HELLO = 0x01,
    PDFS_MSG_PING = 0x02,
    PDFS_MSG_SET_GAIT = 0x03,
    PDFS_MSG_SET_ACTION = 0x04,
    PDFS_MSG_START_TRIAL = 0x05,
    PDFS_MSG_STOP = 0x06,
    PDFS_MSG_POS_FIX = 0x07,
    PDFS_MSG_PARAM_GET = 0x08,
    PDFS_MSG_PARAM_SET = 0x09,
    PDFS_MSG_POLICY_BEGIN = 0x0A,
    PDFS_MSG_POLICY_CHUNK = 0x0B,
    PDFS_MSG_POLICY_COMMIT = 0x0C,
    PDFS_MSG_POLICY_REVERT = 0x0D,
    PDFS_MSG_REBOOT = 0x0E,
    PDFS_MSG_GET_HEALTH = 0x10, /* pdfs/health.h */
    /* test builds only (PDFS_TEST_COMMANDS, env blackpill_f411ce_faulttest): fault on purpose,
     * payload kind:u8 (1 load from an unmapped address, 2 undefined instruction); elsewhere
     * it is an unknown type like any other */
    PDFS_MSG_DEBUG_FAULT = 0x3E,
};
/* device -> host */
enum {
    PDFS_MSG_ACK = 0x80,
    PDFS_MSG_INFO = 0x81,
    PDFS_MSG_TELEMETRY = 0x82,
    PDFS_MSG_PARAM_VALUE = 0x83,
    PDFS_MSG_EVENT = 0x84,
    PDFS_MSG_CYCLE = 0x85,
    PDFS_MSG_HEALTH = 0x86, /* pdfs/health.h */
    PDFS_MSG_NACK = 0x8F,
};

/* payload sizes */
#define PDFS_LEN_SET_GAIT 6u
#define PDFS_LEN_SET_ACTION 6u
#define PDFS_LEN_START_TRIAL 20u
#define PDFS_LEN_STOP 1u
#define PDFS_LEN_POS_FIX 12u
#define PDFS_LEN_PARAM_GET 2u
#define PDFS_LEN_PARAM_SET 6u
#define PDFS_LEN_POLICY_BEGIN 8u
#define PDFS_LEN_POLICY_CHUNK_MIN 5u
#define PDFS_LEN_POLICY_CHUNK_MAX 204u
#define PDFS_POLICY_CHUNK_MAX_DATA 200u
#define PDFS_LEN_ACK 2u
#define PDFS_LEN_INFO 112u
#define PDFS_LEN_TELEMETRY 48u
#define PDFS_LEN_PARAM_VALUE 16u
#define PDFS_LEN_EVENT 10u
#define PDFS_LEN_CYCLE 68u
#define PDFS_LEN_NACK 6u

/* trial modes, states, flags, events (protocol.md) */
enum { PDFS_MODE_OPEN_LOOP = 0, PDFS_MODE_HOST = 1, PDFS_MODE_ONBOARD = 2 };
enum { PDFS_STATE_IDLE = 0, PDFS_STATE_TRIAL = 1, PDFS_STATE_RAMP_DOWN = 2, PDFS_STATE_FAULT = 3 };
enum {
    PDFS_FLAG_TRIAL = 1u << 0,
    PDFS_FLAG_STALE_FIX = 1u << 1,
    PDFS_FLAG_HOST_TIMEOUT = 1u << 2,
    PDFS_FLAG_IMU_FAULT = 1u << 3,
    PDFS_FLAG_POWER_FAULT = 1u << 4,
    PDFS_FLAG_POLICY_FLASH = 1u << 5,
    PDFS_FLAG_CLAMPED = 1u << 6,
    PDFS_FLAG_RAMP_DOWN = 1u << 7,
    PDFS_FLAG_WDT_RESET = 1u << 8,
    PDFS_FLAG_MODE_HOST = 1u << 9,
    PDFS_FLAG_MODE_ONBOARD = 1u << 10,
};
/* flags bits 11-13: END, the last trial's end reason + 1 (PDFS_END_*), 0 before any trial ended
 * since boot and during a trial: every telemetry frame after a trial says how it ended, so a
 * lost TRIAL_ENDED event loses nothing */
#define PDFS_FLAG_END_SHIFT 11u
#define PDFS_FLAG_END_MASK (7u << PDFS_FLAG_END_SHIFT)
enum {
    PDFS_EVT_TRIAL_STARTED = 1,
    PDFS_EVT_TRIAL_ENDED = 2,
    PDFS_EVT_HOST_TIMEOUT = 3,
    PDFS_EVT_STALE_FIX = 4,
    PDFS_EVT_FIX_OK = 5,
    PDFS_EVT_SENSOR_FAULT = 6,
    PDFS_EVT_BOOT = 7,
    PDFS_EVT_POLICY_ACTIVE = 8,
    PDFS_EVT_RX_OVERFLOW = 9,
    PDFS_EVT_FAULT = 10, /* after BOOT when the last reset was a recorded CPU fault: value = exception */
};
enum {
    PDFS_END_HORIZON = 0,
    PDFS_END_STOP = 1,
    PDFS_END_HOST_TIMEOUT = 2,
    PDFS_END_IMU_FAULT = 3,
    PDFS_END_POWER_FAULT = 4,
};
enum {
    PDFS_DECIDED_ONBOARD = 0,
    PDFS_DECIDED_HOST = 1,
    PDFS_DECIDED_OPEN_LOOP = 2,
    PDFS_DECIDED_HELD_STALE = 3,
    PDFS_DECIDED_HELD_LATE = 4,
};

/* gait ranges on the wire (act_v1 / protocol.md SET_GAIT; pdfs/act_v1.h) */
#define PDFS_FREQ_MHZ_MIN PDFS_ACT_V1_FREQ_MHZ_MIN
#define PDFS_FREQ_MHZ_MAX PDFS_ACT_V1_FREQ_MHZ_MAX
#define PDFS_AMP_CDEG_MIN PDFS_ACT_V1_AMP_CDEG_MIN
#define PDFS_AMP_CDEG_MAX PDFS_ACT_V1_AMP_CDEG_MAX
#define PDFS_BIAS_CDEG_MIN PDFS_ACT_V1_BIAS_CDEG_MIN
#define PDFS_BIAS_CDEG_MAX PDFS_ACT_V1_BIAS_CDEG_MAX
#define PDFS_HORIZON_MS_MIN 1000u
#define PDFS_HORIZON_MS_MAX 120000u

/* ---- little-endian byte access ---- */
static inline uint16_t pdfs_msg_rd_u16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
static inline int16_t pdfs_msg_rd_i16(const uint8_t *p) { return (int16_t)pdfs_msg_rd_u16(p); }
static inline uint32_t pdfs_msg_rd_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline int32_t pdfs_msg_rd_i32(const uint8_t *p) { return (int32_t)pdfs_msg_rd_u32(p); }
float pdfs_msg_rd_f32(const uint8_t *p);
static inline void pdfs_msg_wr_u16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static inline void pdfs_msg_wr_i16(uint8_t *p, int16_t v) { pdfs_msg_wr_u16(p, (uint16_t)v); }
static inline void pdfs_msg_wr_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}
static inline void pdfs_msg_wr_i32(uint8_t *p, int32_t v) { pdfs_msg_wr_u32(p, (uint32_t)v); }
void pdfs_msg_wr_f32(uint8_t *p, float v);

/* ---- host -> device payloads ---- */
typedef struct { uint16_t freq_mhz; uint16_t amp_cdeg; int16_t bias_cdeg; } pdfs_msg_gait_t;
typedef struct { int16_t action[3]; } pdfs_msg_set_action_t;
typedef struct {
    uint8_t mode, flags;
    int32_t target_x_mm, target_y_mm;
    uint32_t horizon_ms;
    pdfs_msg_gait_t gait;
} pdfs_msg_start_trial_t;
typedef struct { int32_t x_0p1mm, y_0p1mm; int16_t yaw_1e4rad; uint16_t age_ms; } pdfs_msg_pos_fix_t;
typedef struct { uint16_t id; float value; } pdfs_msg_param_set_t;
typedef struct { uint32_t size, crc32; } pdfs_msg_policy_begin_t;

/* Decoders: PDFS_E_BAD_LENGTH if n is not the payload size, else 0. Range checks are the
 * command handler's (they need the error field index). */
PDFS_MUST_CHECK int pdfs_msg_decode_gait(const uint8_t *p, size_t n, pdfs_msg_gait_t *m);
PDFS_MUST_CHECK int pdfs_msg_decode_set_action(const uint8_t *p, size_t n, pdfs_msg_set_action_t *m);
PDFS_MUST_CHECK int pdfs_msg_decode_start_trial(const uint8_t *p, size_t n, pdfs_msg_start_trial_t *m);
PDFS_MUST_CHECK int pdfs_msg_decode_pos_fix(const uint8_t *p, size_t n, pdfs_msg_pos_fix_t *m);
PDFS_MUST_CHECK int pdfs_msg_decode_param_set(const uint8_t *p, size_t n, pdfs_msg_param_set_t *m);
PDFS_MUST_CHECK int pdfs_msg_decode_policy_begin(const uint8_t *p, size_t n, pdfs_msg_policy_begin_t *m);

/* ---- device -> host payloads ---- */
typedef struct {
    uint8_t req_type, req_seq, proto_version, fw_major, fw_minor, fw_patch, reset_reason, state;
    char build_id[16];
    char spec_id[8];
    uint8_t policy_hash[8];
    uint32_t policy_crc32;
    uint8_t policy_source, n_layers;
    uint16_t dims[4];
    uint32_t baud;
    uint16_t telemetry_hz, accel_lsb_per_g, gyro_lsb_per_dps_x10;
    uint32_t uptime_ms;
    uint16_t max_policy_bytes;
    /* the board's link counters since boot (protocol.md "Counters"), saturating */
    uint32_t tx_dropped[4];  /* replies, events, CYCLE, TELEMETRY (pdfs_link_tx_kind_t order) */
    uint32_t rx_crc_errors, rx_framing_errors;
    uint32_t rx_seq_gaps, rx_seq_behind, rx_retries;
    uint32_t rx_overflow_bytes; /* bytes the UART receiver lost (RX ring full, overrun) */
} pdfs_msg_info_t;

typedef struct {
    uint32_t t_us, tel_seq;
    int16_t accel[3], gyro[3];
    uint16_t bus_mv;
    int16_t current_0p1ma;
    uint16_t power_mw;
    int16_t setpoint_cdeg[3];
    uint16_t freq_mhz, amp_cdeg;
    int16_t bias_cdeg;
    int8_t action[3];
    uint8_t state;
    uint16_t flags;
    uint16_t tel_dropped; /* TELEMETRY frames the board dropped since boot, saturating */
    uint16_t cycle;
} pdfs_msg_telemetry_t;

typedef struct {
    uint8_t req_type, req_seq;
    uint16_t id;
    float value, min, max;
} pdfs_msg_param_value_t;

typedef struct { uint32_t t_us; uint8_t code; int32_t value; } pdfs_msg_event_t;

typedef struct {
    uint32_t t_us;
    uint16_t cycle;
    uint8_t decided_by;
    float obs[12];
    int16_t action[3];
    uint16_t freq_mhz, amp_cdeg;
    int16_t bias_cdeg;
} pdfs_msg_cycle_t;

typedef struct { uint8_t type, seq, error; uint16_t detail; } pdfs_msg_nack_t;

/* Encoders write exactly PDFS_LEN_<MSG> bytes and return that length. */
size_t pdfs_msg_encode_ack(uint8_t *p, uint8_t type, uint8_t seq);
size_t pdfs_msg_encode_nack(uint8_t *p, const pdfs_msg_nack_t *m);
size_t pdfs_msg_encode_info(uint8_t *p, const pdfs_msg_info_t *m);
size_t pdfs_msg_encode_telemetry(uint8_t *p, const pdfs_msg_telemetry_t *m);
size_t pdfs_msg_encode_param_value(uint8_t *p, const pdfs_msg_param_value_t *m);
size_t pdfs_msg_encode_event(uint8_t *p, const pdfs_msg_event_t *m);
size_t pdfs_msg_encode_cycle(uint8_t *p, const pdfs_msg_cycle_t *m);

/* The decoders of device -> host payloads (used by the tests and the fuzzer to check the
 * encoders round-trip; the host's are in Python). */
PDFS_MUST_CHECK int pdfs_msg_decode_telemetry(const uint8_t *p, size_t n, pdfs_msg_telemetry_t *m);
PDFS_MUST_CHECK int pdfs_msg_decode_info(const uint8_t *p, size_t n, pdfs_msg_info_t *m);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_PROTO_H */
