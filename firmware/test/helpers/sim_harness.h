/*
 * Test harness for the firmware running on the simulation HAL (header only, static).
 * The tests talk to the firmware exactly as the host does: protocol frames into the
 * simulated UART line, frames out of it, virtual time advanced through sim_api.h.
 */
#ifndef PDFS_TEST_SIM_HARNESS_H
#define PDFS_TEST_SIM_HARNESS_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "hal/sim/sim_internal.h"
#include "pdfs/app.h"
#include "pdfs/cobs.h"
#include "pdfs/crc.h"
#include "pdfs/frame.h"
#include "pdfs/proto.h"
#include "pdfs/sim_api.h"

#define H_MAX_FRAMES 16384u
#define H_FN static __attribute__((unused))

typedef struct {
    pdfs_frame_t frames[H_MAX_FRAMES];
    uint64_t rx_time_us[H_MAX_FRAMES]; /* virtual time the frame's last byte arrived */
    size_t n;
    pdfs_frame_decoder_t dec;
    uint8_t seq;
    uint64_t wire_bytes; /* bytes received from the device */
} h_state_t;

static h_state_t H;

H_FN void h_drain(void)
{
    uint8_t buf[4096];
    size_t n;
    while ((n = pdfs_sim_uart_tx(buf, sizeof buf)) > 0u) {
        H.wire_bytes += n;
        for (size_t i = 0; i < n; i++) {
            pdfs_frame_t f;
            if (pdfs_frame_feed(&H.dec, buf[i], &f) == 1 && H.n < H_MAX_FRAMES) {
                H.rx_time_us[H.n] = pdfs_sim_time_us();
                H.frames[H.n++] = f;
            }
        }
    }
}

H_FN void h_run_us(uint64_t us)
{
    /* in 1 ms slices so that frame receive times are known to 1 ms */
    while (us > 0u) {
        const uint32_t step = us > 1000u ? 1000u : (uint32_t)us;
        pdfs_sim_advance_us(step);
        h_drain();
        us -= step;
    }
}

H_FN void h_run_ms(uint32_t ms)
{
    h_run_us((uint64_t)ms * 1000u);
}

H_FN void h_clear(void)
{
    H.n = 0;
}

H_FN void h_boot_with(const char *flash_path)
{
    memset(&H, 0, sizeof H);
    pdfs_frame_decoder_init(&H.dec);
    assert_int_equal(pdfs_sim_init(flash_path, 1u), 0);
    h_run_ms(20);
}

H_FN void h_boot(void)
{
    h_boot_with(NULL);
}

/* Send raw wire bytes into the line (retrying while the line FIFO is full). */
H_FN void h_send_wire(const uint8_t *wire, size_t n)
{
    size_t done = 0;
    int guard = 0;
    while (done < n) {
        done += pdfs_sim_uart_rx(wire + done, n - done);
        if (done < n) {
            h_run_ms(1);
            assert_true(++guard < 10000);
        }
    }
}

/* Send one host frame; returns its seq. */
H_FN uint8_t h_send_v(uint8_t ver, uint8_t type, const void *payload, size_t len)
{
    uint8_t body[PDFS_FRAME_MAX_BODY];
    uint8_t wire[PDFS_FRAME_MAX_WIRE];
    const uint8_t seq = H.seq++;
    body[0] = ver;
    body[1] = type;
    body[2] = seq;
    if (len > 0u) {
        memcpy(body + 3, payload, len);
    }
    const uint16_t crc = pdfs_crc16_ccitt(body, len + 3u);
    body[len + 3u] = (uint8_t)crc;
    body[len + 4u] = (uint8_t)(crc >> 8);
    const size_t enc = pdfs_cobs_encode(body, len + 5u, wire, sizeof wire - 1u);
    assert_true(enc > 0u);
    wire[enc] = 0;
    h_send_wire(wire, enc + 1u);
    return seq;
}

H_FN uint8_t h_send(uint8_t type, const void *payload, size_t len)
{
    return h_send_v(PDFS_PROTO_VERSION, type, payload, len);
}

H_FN int h_is_reply_to(const pdfs_frame_t *f, uint8_t type, uint8_t seq)
{
    switch (f->type) {
    case PDFS_MSG_ACK:
    case PDFS_MSG_INFO:
    case PDFS_MSG_PARAM_VALUE:
    case PDFS_MSG_NACK:
        return f->len >= 2u && f->payload[0] == type && f->payload[1] == seq;
    default:
        return 0;
    }
}

/* Run until the reply to (type, seq) arrives (at most max_ms); NULL if none. */
H_FN const pdfs_frame_t *h_wait_reply(uint8_t type, uint8_t seq, uint32_t max_ms)
{
    size_t from = 0;
    for (uint32_t t = 0; t <= max_ms; t++) {
        for (size_t i = from; i < H.n; i++) {
            if (h_is_reply_to(&H.frames[i], type, seq)) {
                return &H.frames[i];
            }
        }
        from = H.n;
        h_run_ms(1);
    }
    return NULL;
}

/* Send and wait for the reply (fails the test if none within 200 ms). */
H_FN const pdfs_frame_t *h_request(uint8_t type, const void *payload, size_t len)
{
    const uint8_t seq = h_send(type, payload, len);
    const pdfs_frame_t *r = h_wait_reply(type, seq, 200);
    assert_non_null(r);
    return r;
}

H_FN void h_expect_ack(uint8_t type, const void *payload, size_t len)
{
    const pdfs_frame_t *r = h_request(type, payload, len);
    if (r->type != PDFS_MSG_ACK) {
        print_error("expected ACK for type 0x%02X, got 0x%02X (NACK error %d detail %d)\n",
                    type, r->type, r->len >= 3 ? r->payload[2] : -1,
                    r->len >= 6 ? pdfs_msg_rd_u16(r->payload + 4) : -1);
    }
    assert_int_equal(r->type, PDFS_MSG_ACK);
}

/* NACK with this error code; returns the detail field. */
H_FN uint16_t h_expect_nack(uint8_t type, const void *payload, size_t len, int error)
{
    const pdfs_frame_t *r = h_request(type, payload, len);
    assert_int_equal(r->type, PDFS_MSG_NACK);
    assert_int_equal(r->payload[2], error);
    return pdfs_msg_rd_u16(r->payload + 4);
}

/* Run ms with the host alive: a PING every 100 ms (an idle gait from SET_GAIT stops when the
 * host is silent for host_timeout_ms, protocol.md "Failsafes"). */
H_FN void h_run_ms_host_alive(uint32_t ms)
{
    while (ms > 0u) {
        const uint32_t step = ms > 100u ? 100u : ms;
        (void)h_send(PDFS_MSG_PING, NULL, 0);
        h_run_ms(step);
        ms -= step;
    }
}

H_FN size_t h_count(uint8_t type, size_t from)
{
    size_t c = 0;
    for (size_t i = from; i < H.n; i++) {
        c += H.frames[i].type == type;
    }
    return c;
}

/* index of the first frame of `type` at or after `from` (and event code if type is EVENT
 * and code >= 0), or -1 */
H_FN long h_find(uint8_t type, int event_code, size_t from)
{
    for (size_t i = from; i < H.n; i++) {
        if (H.frames[i].type == type &&
            (event_code < 0 || (H.frames[i].len >= 5u && H.frames[i].payload[4] == event_code))) {
            return (long)i;
        }
    }
    return -1;
}

H_FN pdfs_msg_telemetry_t h_telemetry(size_t i)
{
    pdfs_msg_telemetry_t t;
    assert_int_equal(H.frames[i].type, PDFS_MSG_TELEMETRY);
    assert_int_equal(pdfs_msg_decode_telemetry(H.frames[i].payload, H.frames[i].len, &t), 0);
    return t;
}

/* the last telemetry frame received */
H_FN pdfs_msg_telemetry_t h_last_telemetry(void)
{
    for (size_t i = H.n; i-- > 0u;) {
        if (H.frames[i].type == PDFS_MSG_TELEMETRY) {
            return h_telemetry(i);
        }
    }
    fail_msg("no telemetry received");
    pdfs_msg_telemetry_t none;
    memset(&none, 0, sizeof none);
    return none;
}

H_FN pdfs_msg_info_t h_hello(void)
{
    const pdfs_frame_t *r = h_request(PDFS_MSG_HELLO, NULL, 0);
    assert_int_equal(r->type, PDFS_MSG_INFO);
    pdfs_msg_info_t info;
    assert_int_equal(pdfs_msg_decode_info(r->payload, r->len, &info), 0);
    return info;
}

/* ---- message builders ---- */

H_FN size_t h_gait(uint8_t *p, uint16_t f_mhz, uint16_t a_cdeg, int16_t b_cdeg)
{
    pdfs_msg_wr_u16(p, f_mhz);
    pdfs_msg_wr_u16(p + 2, a_cdeg);
    pdfs_msg_wr_i16(p + 4, b_cdeg);
    return 6;
}

H_FN size_t h_start(uint8_t *p, uint8_t mode, int32_t tx_mm, int32_t ty_mm, uint32_t horizon_ms,
                      uint16_t f_mhz, uint16_t a_cdeg, int16_t b_cdeg)
{
    p[0] = mode;
    p[1] = 0;
    pdfs_msg_wr_i32(p + 2, tx_mm);
    pdfs_msg_wr_i32(p + 6, ty_mm);
    pdfs_msg_wr_u32(p + 10, horizon_ms);
    h_gait(p + 14, f_mhz, a_cdeg, b_cdeg);
    return 20;
}

H_FN size_t h_posfix(uint8_t *p, double x_m, double y_m, double yaw, uint16_t age_ms)
{
    pdfs_msg_wr_i32(p, (int32_t)(x_m * 1e4));
    pdfs_msg_wr_i32(p + 4, (int32_t)(y_m * 1e4));
    pdfs_msg_wr_i16(p + 8, (int16_t)(yaw * 1e4));
    pdfs_msg_wr_u16(p + 10, age_ms);
    return 12;
}

H_FN void h_send_posfix(double x_m, double y_m, double yaw)
{
    uint8_t p[12];
    h_posfix(p, x_m, y_m, yaw, 0);
    (void)h_send(PDFS_MSG_POS_FIX, p, 12);
}

#endif /* PDFS_TEST_SIM_HARNESS_H */
