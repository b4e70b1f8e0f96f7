/*
 * COBS and frame decoder/encoder: the shared vectors (spec/vectors/protocol_v2.json through
 * firmware/test/vectors/protocol_vectors.h) and wire tests in the style of pymavlink's:
 * split a frame at every byte, truncate it at every length, flip every single bit, garbage
 * followed by a valid frame, oversize input.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "pdfs/cobs.h"
#include "pdfs/crc.h"
#include "pdfs/frame.h"
#include "../vectors/protocol_vectors.h"

static uint32_t lcg_state = 12345u;
static uint32_t lcg(void)
{
    lcg_state = lcg_state * 1664525u + 1013904223u;
    return lcg_state >> 8;
}

typedef struct {
    pdfs_frame_t got[8];
    int n;
    int errors;
} feed_result_t;

static void feed(pdfs_frame_decoder_t *d, const uint8_t *b, size_t n, feed_result_t *r)
{
    for (size_t i = 0; i < n; i++) {
        pdfs_frame_t f;
        const int rc = pdfs_frame_feed(d, b[i], &f);
        if (rc == 1) {
            if (r->n < 8) {
                r->got[r->n] = f;
            }
            r->n++;
        } else if (rc < 0) {
            r->errors++;
        }
    }
}

static int frame_equals_vector(const pdfs_frame_t *f, const pv_frame_t *v)
{
    return f->ver == PDFS_PROTO_VERSION && f->type == v->type && f->seq == v->seq && f->len == v->payload_len &&
           memcmp(f->payload, v->payload, v->payload_len) == 0;
}

static void test_crc16_vectors(void **state)
{
    (void)state;
    for (size_t i = 0; i < PV_N_CRC16; i++) {
        assert_int_equal(pdfs_crc16_ccitt(pv_crc16[i].data, pv_crc16[i].len), pv_crc16[i].crc);
    }
}

static void test_cobs_vectors(void **state)
{
    (void)state;
    uint8_t buf[600];
    for (size_t i = 0; i < PV_N_COBS; i++) {
        const pv_cobs_t *v = &pv_cobs[i];
        const size_t n = pdfs_cobs_encode(v->raw, v->raw_len, buf, sizeof buf);
        assert_int_equal(n, v->enc_len);
        assert_memory_equal(buf, v->enc, n);
        assert_true(n <= PDFS_COBS_MAX_ENCODED(v->raw_len));
        const int m = pdfs_cobs_decode(v->enc, v->enc_len, buf, sizeof buf);
        assert_int_equal(m, v->raw_len);
        if (m > 0) {
            assert_memory_equal(buf, v->raw, (size_t)m);
        }
    }
}

static void test_cobs_roundtrip_random(void **state)
{
    (void)state;
    static uint8_t raw[1200], enc[1300], dec[1200];
    for (size_t len = 0; len <= 1100; len += (len < 600 ? 1 : 37)) {
        const uint32_t zero_every = 1u + lcg() % 40u;
        for (size_t i = 0; i < len; i++) {
            raw[i] = (lcg() % zero_every == 0u) ? 0u : (uint8_t)(1u + lcg() % 255u);
        }
        const size_t n = pdfs_cobs_encode(raw, len, enc, sizeof enc);
        assert_true(n > 0u && n <= PDFS_COBS_MAX_ENCODED(len));
        assert_null(memchr(enc, 0, n));
        assert_int_equal(pdfs_cobs_decode(enc, n, dec, sizeof dec), (int)len);
        assert_memory_equal(dec, raw, len);
        /* too small an output: 0, never an overrun */
        assert_int_equal(pdfs_cobs_encode(raw, len, enc, n - 1u), 0);
    }
}

static void test_cobs_decode_errors(void **state)
{
    (void)state;
    uint8_t out[16];
    static const uint8_t zero_inside[] = {0x03, 0x11, 0x00, 0x22};
    static const uint8_t overrun[] = {0x05, 0x11, 0x22};
    static const uint8_t long_out[] = {0x06, 1, 2, 3, 4, 5};
    assert_int_equal(pdfs_cobs_decode(zero_inside, sizeof zero_inside, out, sizeof out), PDFS_E_FRAMING);
    assert_int_equal(pdfs_cobs_decode(overrun, sizeof overrun, out, sizeof out), PDFS_E_FRAMING);
    assert_int_equal(pdfs_cobs_decode(long_out, sizeof long_out, out, 3), PDFS_E_FRAMING);
}

static void test_frame_encode_matches_vectors(void **state)
{
    (void)state;
    uint8_t wire[PDFS_FRAME_MAX_WIRE];
    for (size_t i = 0; i < PV_N_FRAMES; i++) {
        const pv_frame_t *v = &pv_frames[i];
        const size_t n = pdfs_frame_encode(v->type, v->seq, v->payload, v->payload_len, wire, sizeof wire);
        assert_int_equal(n, v->wire_len);
        assert_memory_equal(wire, v->wire, n);
        assert_int_equal(n, PDFS_FRAME_WIRE_SIZE(v->payload_len));
    }
}

static void test_frame_decode_vectors(void **state)
{
    (void)state;
    for (size_t i = 0; i < PV_N_FRAMES; i++) {
        pdfs_frame_decoder_t d;
        feed_result_t r = {0};
        pdfs_frame_decoder_init(&d);
        feed(&d, pv_frames[i].wire, pv_frames[i].wire_len, &r);
        assert_int_equal(r.n, 1);
        assert_int_equal(r.errors, 0);
        assert_true(frame_equals_vector(&r.got[0], &pv_frames[i]));
        assert_int_equal(d.stats.frames_ok, 1);
    }
}

/* every split point, and byte-at-a-time (split everywhere) */
static void test_split_at_every_byte(void **state)
{
    (void)state;
    for (size_t i = 0; i < PV_N_FRAMES; i++) {
        const pv_frame_t *v = &pv_frames[i];
        for (size_t k = 0; k <= v->wire_len; k++) {
            pdfs_frame_decoder_t d;
            feed_result_t r = {0};
            pdfs_frame_decoder_init(&d);
            feed(&d, v->wire, k, &r);
            assert_int_equal(r.n, k == v->wire_len ? 1 : 0);
            feed(&d, v->wire + k, v->wire_len - k, &r);
            assert_int_equal(r.n, 1);
            assert_int_equal(r.errors, 0);
            assert_true(frame_equals_vector(&r.got[0], v));
        }
    }
}

/* truncated at every length, closed by a delimiter (a lost tail): dropped and counted,
 * and the next frame decodes */
static void test_truncate_at_every_length(void **state)
{
    (void)state;
    const pv_frame_t *next = &pv_frames[1]; /* ping */
    for (size_t i = 0; i < PV_N_FRAMES; i++) {
        const pv_frame_t *v = &pv_frames[i];
        for (size_t k = 1; k + 1u < v->wire_len; k++) {
            pdfs_frame_decoder_t d;
            feed_result_t r = {0};
            pdfs_frame_decoder_init(&d);
            static const uint8_t delim = 0;
            feed(&d, v->wire, k, &r);
            feed(&d, &delim, 1, &r);
            assert_int_equal(r.n, 0);
            assert_int_equal(r.errors, 1);
            assert_int_equal(d.stats.crc_errors + d.stats.framing_errors, 1);
            feed(&d, next->wire, next->wire_len, &r);
            assert_int_equal(r.n, 1);
            assert_true(frame_equals_vector(&r.got[0], next));
        }
    }
}

/* every single bit of every frame flipped: never a frame that differs from what was sent,
 * and the stream recovers for the frame after next at the latest (a flipped delimiter
 * merges two frames) */
static void test_flip_every_bit(void **state)
{
    (void)state;
    const pv_frame_t *a = &pv_frames[1]; /* ping */
    const pv_frame_t *b = &pv_frames[2]; /* set_gait */
    uint8_t wire[PDFS_FRAME_MAX_WIRE];
    for (size_t i = 0; i < PV_N_FRAMES; i++) {
        const pv_frame_t *v = &pv_frames[i];
        for (size_t bit = 0; bit < (size_t)v->wire_len * 8u; bit++) {
            memcpy(wire, v->wire, v->wire_len);
            wire[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
            pdfs_frame_decoder_t d;
            feed_result_t r = {0};
            pdfs_frame_decoder_init(&d);
            feed(&d, wire, v->wire_len, &r);
            feed(&d, a->wire, a->wire_len, &r);
            feed(&d, b->wire, b->wire_len, &r);
            int saw_b = 0;
            for (int k = 0; k < r.n && k < 8; k++) {
                const int ok = frame_equals_vector(&r.got[k], a) || frame_equals_vector(&r.got[k], b);
                assert_true(ok); /* the corrupted frame is never accepted */
                saw_b |= frame_equals_vector(&r.got[k], b);
            }
            assert_true(saw_b);
            assert_true(r.errors >= 1);
        }
    }
}

static void test_garbage_then_valid(void **state)
{
    (void)state;
    uint8_t garbage[600];
    for (int trial = 0; trial < 300; trial++) {
        const size_t n = (size_t)(lcg() % sizeof garbage);
        const int with_zeros = trial % 2;
        for (size_t i = 0; i < n; i++) {
            garbage[i] = with_zeros ? (uint8_t)lcg() : (uint8_t)(1u + lcg() % 255u);
        }
        const pv_frame_t *v = &pv_frames[(size_t)trial % PV_N_FRAMES];
        pdfs_frame_decoder_t d;
        feed_result_t r = {0};
        pdfs_frame_decoder_init(&d);
        static const uint8_t delim = 0;
        feed(&d, garbage, n, &r);
        feed(&d, &delim, 1, &r); /* the receiver resynchronises at the next zero */
        const int before = r.n;
        feed(&d, v->wire, v->wire_len, &r);
        assert_int_equal(r.n, before + 1);
        assert_true(frame_equals_vector(&r.got[before < 8 ? before : 7], v) || before >= 8);
    }
}

static void test_bad_frame_vectors(void **state)
{
    (void)state;
    for (size_t i = 0; i < PV_N_BAD; i++) {
        const pv_bad_t *b = &pv_bad[i];
        pdfs_frame_decoder_t d;
        feed_result_t r = {0};
        pdfs_frame_decoder_init(&d);
        feed(&d, b->wire, b->wire_len, &r);
        if (d.stats.crc_errors != b->crc_errors || d.stats.framing_errors != b->framing_errors ||
            r.n != b->n_frames) {
            print_error("%s: crc %u/%u framing %u/%u frames %d/%u\n", b->name, d.stats.crc_errors,
                        b->crc_errors, d.stats.framing_errors, b->framing_errors, r.n, b->n_frames);
        }
        assert_int_equal(d.stats.crc_errors, b->crc_errors);
        assert_int_equal(d.stats.framing_errors, b->framing_errors);
        assert_int_equal(r.n, b->n_frames);
        for (int k = 0; k < r.n && k < 8; k++) {
            assert_int_equal(r.got[k].type, b->frames[k].type);
            assert_int_equal(r.got[k].seq, b->frames[k].seq);
        }
    }
}

static void test_max_and_oversize(void **state)
{
    (void)state;
    uint8_t payload[PDFS_FRAME_MAX_PAYLOAD + 1];
    uint8_t wire[PDFS_FRAME_MAX_WIRE + 8];
    for (size_t i = 0; i < sizeof payload; i++) {
        payload[i] = (uint8_t)(i * 7u);
    }
    /* the largest frame */
    const size_t n = pdfs_frame_encode(0x8F, 9, payload, PDFS_FRAME_MAX_PAYLOAD, wire, sizeof wire);
    assert_true(n > 0u && n <= PDFS_FRAME_MAX_WIRE);
    pdfs_frame_decoder_t d;
    feed_result_t r = {0};
    pdfs_frame_decoder_init(&d);
    feed(&d, wire, n, &r);
    assert_int_equal(r.n, 1);
    assert_int_equal(r.got[0].len, PDFS_FRAME_MAX_PAYLOAD);
    assert_memory_equal(r.got[0].payload, payload, PDFS_FRAME_MAX_PAYLOAD);
    /* one byte more is refused by the encoder; the output buffer bound is respected */
    assert_int_equal(pdfs_frame_encode(0x8F, 9, payload, PDFS_FRAME_MAX_PAYLOAD + 1u, wire, sizeof wire), 0);
    assert_int_equal(pdfs_frame_encode(0x8F, 9, payload, 10, wire, 12), 0);
    /* 300 non-zero bytes: one framing error, then recovery */
    uint8_t junk[300];
    memset(junk, 0x55, sizeof junk);
    static const uint8_t delim = 0;
    feed(&d, junk, sizeof junk, &r);
    feed(&d, &delim, 1, &r);
    assert_int_equal(d.stats.framing_errors, 1);
    feed(&d, pv_frames[0].wire, pv_frames[0].wire_len, &r);
    assert_int_equal(r.n, 2);
    assert_true(frame_equals_vector(&r.got[1], &pv_frames[0]));
    /* idle delimiters are not errors */
    feed(&d, &delim, 1, &r);
    feed(&d, &delim, 1, &r);
    assert_int_equal(d.stats.framing_errors, 1);
    assert_int_equal(d.stats.crc_errors, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crc16_vectors),
        cmocka_unit_test(test_cobs_vectors),
        cmocka_unit_test(test_cobs_roundtrip_random),
        cmocka_unit_test(test_cobs_decode_errors),
        cmocka_unit_test(test_frame_encode_matches_vectors),
        cmocka_unit_test(test_frame_decode_vectors),
        cmocka_unit_test(test_split_at_every_byte),
        cmocka_unit_test(test_truncate_at_every_length),
        cmocka_unit_test(test_flip_every_bit),
        cmocka_unit_test(test_garbage_then_valid),
        cmocka_unit_test(test_bad_frame_vectors),
        cmocka_unit_test(test_max_and_oversize),
    };
    return cmocka_run_group_tests_name("framing", tests, NULL, NULL);
}
