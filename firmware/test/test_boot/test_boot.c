/*
 * The boot delimiter (protocol.md, Framing): after every boot the first byte the board
 * sends is a lone 0x00, before the BOOT event, so that a frame a reset tore off ends there:
 * the host's decoder drops the torn bytes as one error and decodes the BOOT event intact.
 * Checked for each way the board boots (power-on, REBOOT, watchdog, reset pin, brown-out),
 * and with a host decoder fed half a frame and then the boot output. The host decoder here
 * is the firmware's own byte-fed decoder (frame.c), which the shared vectors hold to the
 * same counts as the Python one (test_framing, tests/host/test_protocol_vectors.py).
 */
#include "../helpers/sim_harness.h"

#include "hal/hal.h"

#define RAW_MAX 8192u

typedef struct {
    uint8_t b[RAW_MAX];
    size_t n;
} raw_t;

static raw_t R;

/* Advance and keep every byte from the board, in order, without decoding. */
static void raw_run_us(uint64_t us, uint32_t step_us)
{
    while (us > 0u) {
        const uint32_t step = us > step_us ? step_us : (uint32_t)us;
        pdfs_sim_advance_us(step);
        R.n += pdfs_sim_uart_tx(R.b + R.n, RAW_MAX - R.n);
        assert_true(R.n < RAW_MAX);
        us -= step;
    }
}

/* The frames a fresh decoder finds in `bytes`, with its error counts. */
typedef struct {
    pdfs_frame_t frames[64];
    size_t n;
    pdfs_frame_stats_t stats;
} decoded_t;

static decoded_t decode(const uint8_t *a, size_t na, const uint8_t *b, size_t nb)
{
    decoded_t d;
    memset(&d, 0, sizeof d);
    pdfs_frame_decoder_t dec;
    pdfs_frame_decoder_init(&dec);
    for (size_t i = 0; i < na + nb; i++) {
        pdfs_frame_t f;
        if (pdfs_frame_feed(&dec, i < na ? a[i] : b[i - na], &f) == 1 && d.n < 64u) {
            d.frames[d.n++] = f;
        }
    }
    d.stats = dec.stats;
    return d;
}

/* EVENT payload: t_us:u32 code:u8 pad:u8 value:i32 (protocol.md) */
static int is_boot_event(const pdfs_frame_t *f, int reason)
{
    return f->type == PDFS_MSG_EVENT && f->len == PDFS_LEN_EVENT &&
           f->payload[4] == PDFS_EVT_BOOT && pdfs_msg_rd_i32(f->payload + 6) == reason;
}

/* Half of a TELEMETRY frame as it would be on the line when the board resets. */
static size_t half_telemetry_frame(uint8_t *out)
{
    pdfs_msg_telemetry_t t;
    memset(&t, 0, sizeof t);
    t.t_us = 123456u;
    t.tel_seq = 77u;
    t.bus_mv = 7400u;
    t.power_mw = 2100u;
    t.setpoint_cdeg[0] = -1234;
    uint8_t payload[PDFS_LEN_TELEMETRY];
    const size_t len = pdfs_msg_encode_telemetry(payload, &t);
    uint8_t wire[PDFS_FRAME_MAX_WIRE];
    const size_t n = pdfs_frame_encode(PDFS_MSG_TELEMETRY, 9u, payload, len, wire, sizeof wire);
    assert_true(n > 10u);
    memcpy(out, wire, n / 2u);
    return n / 2u;
}

static int setup(void **state)
{
    (void)state;
    memset(&R, 0, sizeof R);
    return 0;
}

static void test_power_on_first_byte_is_a_delimiter(void **state)
{
    (void)state;
    assert_int_equal(pdfs_sim_init(NULL, 1u), 0);
    raw_run_us(20000u, 1000u);
    assert_true(R.n > 2u);
    assert_int_equal(R.b[0], 0x00);
    assert_int_not_equal(R.b[1], 0x00); /* one delimiter, then the BOOT frame */
    const decoded_t d = decode(R.b, R.n, NULL, 0);
    assert_true(d.n >= 1u);
    assert_true(is_boot_event(&d.frames[0], HAL_RESET_POWER_ON));
    assert_int_equal(d.stats.crc_errors + d.stats.framing_errors, 0);
}

static void test_half_frame_then_boot_output_decodes_boot(void **state)
{
    (void)state;
    assert_int_equal(pdfs_sim_init(NULL, 1u), 0);
    raw_run_us(20000u, 1000u);
    uint8_t torn[PDFS_FRAME_MAX_WIRE];
    const size_t nt = half_telemetry_frame(torn);

    const decoded_t d = decode(torn, nt, R.b, R.n);
    assert_true(d.n >= 1u);
    assert_true(is_boot_event(&d.frames[0], HAL_RESET_POWER_ON));
    /* the torn half is one dropped frame: a framing error, or a CRC error when the cut
     * falls on a COBS block boundary (as here: the zero-filled payload is all short blocks) */
    assert_int_equal(d.stats.crc_errors + d.stats.framing_errors, 1);

    /* without the delimiter the torn half and the BOOT frame merge into one bad frame */
    const decoded_t without = decode(torn, nt, R.b + 1, R.n - 1u);
    assert_true(without.n == 0u || !is_boot_event(&without.frames[0], HAL_RESET_POWER_ON));
    assert_int_equal(without.stats.crc_errors + without.stats.framing_errors, 1);
}

/* A reset that tears a frame: the board is reset while a frame is half-way out. */
static void reset_mid_frame(int reason)
{
    assert_int_equal(pdfs_sim_init(NULL, 1u), 0);
    raw_run_us(50000u, 1000u);          /* boot frames and a few telemetry frames */
    assert_true(R.n > 0u);
    /* step one byte time at a time until the line is 10 bytes into a frame */
    size_t frame_start = R.n;
    for (int guard = 0; R.b[R.n - 1u] == 0x00 || R.n - frame_start < 10u; guard++) {
        assert_true(guard < 2000);
        raw_run_us(87u, 87u);
        frame_start = R.n;
        while (frame_start > 0u && R.b[frame_start - 1u] != 0x00) {
            frame_start--;
        }
    }
    const size_t cut = R.n;

    pdfs_sim_reset(reason);
    raw_run_us(30000u, 1000u);
    assert_true(R.n > cut + 2u);
    assert_int_equal(R.b[cut], 0x00);        /* the first byte after the boot */

    /* a host decoder that saw the torn frame's head decodes the BOOT event intact */
    const decoded_t d = decode(R.b + frame_start, cut - frame_start, R.b + cut, R.n - cut);
    assert_true(d.n >= 1u);
    assert_true(is_boot_event(&d.frames[0], reason));
    assert_int_equal(d.stats.crc_errors + d.stats.framing_errors, 1);
}

static void test_pin_reset_mid_frame(void **state)
{
    (void)state;
    reset_mid_frame(HAL_RESET_PIN);
}

static void test_brown_out_mid_frame(void **state)
{
    (void)state;
    reset_mid_frame(HAL_RESET_BROWN_OUT);
}

/* Run in 10 us steps until the reset of `reason` happens; returns R.n before that step
 * (the line was idle or drained at the reset: every byte after it is the new boot's). */
static size_t run_until_reset(int reason, int max_steps)
{
    const uint32_t before = pdfs_sim_reset_count(reason);
    for (int guard = 0; guard < max_steps; guard++) {
        const size_t at = R.n;
        raw_run_us(10u, 10u);
        if (pdfs_sim_reset_count(reason) != before) {
            return at;
        }
    }
    fail_msg("no reset of reason %d", reason);
    return 0;
}

static void test_reboot_sends_delimiter_before_boot(void **state)
{
    (void)state;
    assert_int_equal(pdfs_sim_init(NULL, 1u), 0);
    raw_run_us(20000u, 1000u);
    h_send(PDFS_MSG_REBOOT, NULL, 0);
    const size_t from = R.n;
    const size_t boot_at = run_until_reset(HAL_RESET_SOFTWARE, 10000);
    raw_run_us(20000u, 1000u);
    /* the ACK went out whole before the reset (it waits for the line to drain) ... */
    const decoded_t ack = decode(R.b + from, boot_at - from, NULL, 0);
    assert_true(ack.n >= 1u && ack.frames[ack.n - 1u].type == PDFS_MSG_ACK);
    assert_int_equal(R.b[boot_at - 1u], 0x00);
    /* ... then the boot's lone delimiter and the BOOT event */
    assert_true(R.n > boot_at + 2u);
    assert_int_equal(R.b[boot_at], 0x00);
    const decoded_t d = decode(R.b + boot_at, R.n - boot_at, NULL, 0);
    assert_true(d.n >= 1u);
    assert_true(is_boot_event(&d.frames[0], HAL_RESET_SOFTWARE));
    assert_int_equal(d.stats.crc_errors + d.stats.framing_errors, 0);
}

static void test_watchdog_reset_sends_delimiter_before_boot(void **state)
{
    (void)state;
    assert_int_equal(pdfs_sim_init(NULL, 1u), 0);
    raw_run_us(50000u, 1000u);
    pdfs_sim_stall_ms(5000);
    /* the stalled loop sends nothing: the line drains, then stays silent until the
     * watchdog resets the board 2 s after the last kick */
    raw_run_us(1900000u, 1000u);
    assert_int_equal(pdfs_sim_reset_count(HAL_RESET_WATCHDOG), 0);
    const size_t boot_at = run_until_reset(HAL_RESET_WATCHDOG, 20000);
    raw_run_us(30000u, 1000u);
    assert_true(R.n > boot_at + 2u);
    assert_int_equal(R.b[boot_at - 1u], 0x00);   /* the last frame before the reset was whole */
    assert_int_equal(R.b[boot_at], 0x00);        /* then the boot's lone delimiter */
    const decoded_t d = decode(R.b + boot_at, R.n - boot_at, NULL, 0);
    assert_true(d.n >= 1u);
    assert_true(is_boot_event(&d.frames[0], HAL_RESET_WATCHDOG));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_power_on_first_byte_is_a_delimiter, setup),
        cmocka_unit_test_setup(test_half_frame_then_boot_output_decodes_boot, setup),
        cmocka_unit_test_setup(test_pin_reset_mid_frame, setup),
        cmocka_unit_test_setup(test_brown_out_mid_frame, setup),
        cmocka_unit_test_setup(test_reboot_sends_delimiter_before_boot, setup),
        cmocka_unit_test_setup(test_watchdog_reset_sends_delimiter_before_boot, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
