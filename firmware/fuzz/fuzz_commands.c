/*
 * libFuzzer target: the whole firmware (command handler, control core, policy upload,
 * parameters, trials, failsafes, resets) on the fuzz HAL (fuzz_hal.h: virtual time runs only
 * when a record asks for it), fed host traffic built from the input.
 *
 * The firmware boots once; every input starts from a snapshot of that power-on state
 * (PDFS_FUZZ_CHECK_BOOT=1 runs every input a second time from a real power-on and aborts
 * unless the booted state and everything the board sends are byte-equal).
 *
 * Input: a sequence of records [k][fields]. k & 15 is the record, k >> 4 picks the virtual
 * time run after it (DT_MS). Records:
 *   0, 10-15 CMD     [type][seq][len][payload]  a frame with a valid CRC and version
 *   1  RAW      [len][bytes]                line bytes (garbage, partial frames, broken COBS)
 *   2  BURST    [reps][len][bytes]          the bytes reps+1 times with no main-loop pass
 *                                           in between (RX ring overflow)
 *   3  UPLOAD   [flags][seq][pos]           POLICY_BEGIN, every CHUNK and COMMIT of the
 *                                           compiled-in policy blob (flags: chunk size, a
 *                                           corrupted byte, a wrong CRC, flash failures, a
 *                                           skipped chunk and the resume, no COMMIT)
 *   4  TIME     [lo][hi]                    run (lo | hi << 8) % 1024 ms more
 *   5  SENSOR   [b]                         IMU (b & 1 = 0) or power sensor: normal, NACK,
 *                                           hung bus ((b >> 1) % 3)
 *   6  RESET    [reason]                    a board reset (protocol.md reset reasons)
 *   7  STALL    [n]                         the main loop stalls for 10 * n ms
 *   8  VERSION  [ver][type][seq][len][payload]  a frame with a valid CRC and any version
 *   9  BADCRC   [type][seq][len][payload]   a frame whose CRC is wrong
 * Work per input is bounded: MAX_MS of virtual time, MAX_RESETS RESET and MAX_UPLOADS UPLOAD
 * records (the records beyond are skipped); an input ends with a main-loop pass and the TX
 * ring flushed to the host.
 *
 * Invariants (abort on violation): every device frame on the line decodes (no CRC or framing
 * error at the host side, except the one frame a reset cut off mid-wire), is protocol version
 * PDFS_PROTO_VERSION and of a type 0x80-0x8F; every reply (ACK, NACK, INFO, PARAM_VALUE,
 * HEALTH) echoes the type and seq of a frame the firmware read in this input; TELEMETRY has
 * its length and its tel_seq only grows within one boot.
 *
 * At exit it prints how many inputs reached each command's ACK and NACK, each trial state and
 * end reason, each event, decision kind and reset, and the upload outcomes.
 * PDFS_FUZZ_TRACE=1 prints every device frame (for reading one input).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_hal.h"
#include "hal/hal.h"
#include "pdfs/app.h"
#include "pdfs/frame.h"
#include "pdfs/policy.h"
#include "pdfs/proto.h"

#define MAX_MS 1200u     /* virtual time per input */
#define MAX_RESETS 2u    /* RESET records per input */
#define MAX_UPLOADS 1u   /* UPLOAD records per input */
static const uint16_t DT_MS[16] = {0, 0, 0, 0, 0, 0, 0, 0, 1, 2, 5, 10, 20, 50, 100, 200};

enum { OP_CMD, OP_RAW, OP_BURST, OP_UPLOAD, OP_TIME, OP_SENSOR, OP_RESET, OP_STALL, OP_VERSION,
       OP_BADCRC };

/* ---- the host's side of the framing (protocol.md, Framing) ------------------------------
 * An implementation of its own (COBS, table-driven CRC-16/CCITT-FALSE), as the Python host
 * has: the checks do not run the code they check, and cost a table lookup per byte. */

static uint16_t g_crc16_table[256];

static void crc16_init(void)
{
    for (unsigned b = 0; b < 256u; b++) {
        uint16_t c = (uint16_t)(b << 8);
        for (int k = 0; k < 8; k++) {
            c = (uint16_t)((c & 0x8000u) ? (c << 1) ^ 0x1021u : c << 1);
        }
        g_crc16_table[b] = c;
    }
}

static uint32_t g_crc32_table[256];

static void crc32_init(void)
{
    for (uint32_t b = 0; b < 256u; b++) {
        uint32_t c = b;
        for (int k = 0; k < 8; k++) {
            c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : c >> 1;
        }
        g_crc32_table[b] = c;
    }
}

/* CRC-32 as zlib.crc32(data) (the blob's and POLICY_BEGIN's, docs/contracts.md 6) */
static uint32_t crc32(const uint8_t *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    while (n-- > 0u) {
        c = (c >> 8) ^ g_crc32_table[(c ^ *p++) & 0xFFu];
    }
    return c ^ 0xFFFFFFFFu;
}

static uint16_t crc16(const uint8_t *p, size_t n)
{
    uint16_t c = 0xFFFFu;
    while (n-- > 0u) {
        c = (uint16_t)((c << 8) ^ g_crc16_table[((c >> 8) ^ *p++) & 0xFFu]);
    }
    return c;
}

/* The host's decoder, a byte at a time (COBS undone as the bytes arrive, so no frame is
 * copied twice; no memcpy or memchr, which ASan intercepts and checks on every call: a
 * seventh of the run went there). A frame: up to PDFS_FRAME_MAX_ENCODED bytes before its
 * delimiter (more: an overflow), whole COBS blocks, at least PDFS_FRAME_MIN_BODY decoded
 * bytes, its CRC-16 right. */
typedef struct {
    uint8_t body[PDFS_FRAME_MAX_BODY];
    size_t n;         /* encoded bytes since the last delimiter (at most MAX_ENCODED) */
    size_t o;         /* decoded bytes in body */
    unsigned left;    /* data bytes still to come in the current COBS block */
    bool zero_due;    /* the block before ended in an implied zero (its code was not 0xFF) */
    bool bad;         /* a block that does not fit the body */
    bool overflow;    /* more than PDFS_FRAME_MAX_ENCODED bytes */
} host_dec_t;

/* a decoded frame: its payload points into the decoder (valid until its next byte) */
typedef struct {
    uint8_t ver, type, seq, len;
    const uint8_t *payload;
} host_frame_t;

static bool host_mid_frame(const host_dec_t *d)
{
    return d->n > 0u || d->overflow;
}

static void host_byte(host_dec_t *d, uint8_t c) /* c != 0 */
{
    if (d->n == PDFS_FRAME_MAX_ENCODED) {
        d->overflow = true;
        return;
    }
    d->n++;
    if (d->left == 0u) { /* a code byte */
        if (d->zero_due) {
            if (d->o >= sizeof d->body) {
                d->bad = true;
            } else {
                d->body[d->o++] = 0u;
            }
        }
        d->left = (unsigned)c - 1u;
        d->zero_due = c != 0xFFu;
        return;
    }
    d->left--;
    if (d->o >= sizeof d->body) {
        d->bad = true;
    } else {
        d->body[d->o++] = c;
    }
}

/* The delimiter: 1 a frame in *f, 0 nothing (an empty frame), -1 a frame that does not
 * decode (too long, COBS, length, CRC). */
static int host_close(host_dec_t *d, host_frame_t *f)
{
    const size_t n = d->n, o = d->o;
    const bool overflow = d->overflow, broken = d->bad || d->left != 0u;
    d->n = d->o = 0;
    d->left = 0;
    d->zero_due = d->bad = d->overflow = false;
    if (n == 0u && !overflow) {
        return 0;
    }
    if (overflow || broken || o < PDFS_FRAME_MIN_BODY ||
        crc16(d->body, o - 2u) != (uint16_t)(d->body[o - 2u] | d->body[o - 1u] << 8)) {
        return -1;
    }
    f->ver = d->body[0];
    f->type = d->body[1];
    f->seq = d->body[2];
    f->len = (uint8_t)(o - 5u);
    f->payload = d->body + 3;
    return 1;
}

/* n line bytes: on_close(result, frame) at every delimiter that ends a non-empty frame */
static void host_feed(host_dec_t *d, const uint8_t *b, size_t n,
                      void (*on_close)(int rc, const host_frame_t *f))
{
    for (size_t j = 0; j < n; j++) {
        if (b[j] != 0u) {
            host_byte(d, b[j]);
            continue;
        }
        host_frame_t f;
        const int rc = host_close(d, &f);
        if (rc != 0) {
            on_close(rc, &f);
        }
    }
}

/* COBS of body[0..n) (n <= PDFS_FRAME_MAX_BODY < 254: one code per zero) and the delimiter */
static size_t host_encode(const uint8_t *body, size_t n, uint8_t *out)
{
    size_t code_at = 0, o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < n; i++) {
        if (body[i] == 0u) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = body[i];
            code++;
        }
    }
    out[code_at] = code;
    out[o++] = 0u;
    return o;
}

/* ---- per input ------------------------------------------------------------------------ */

static host_dec_t g_host;  /* the host's view of the board's TX line */
static host_dec_t g_board; /* the bytes the firmware read (hal_uart_read), framed */
static uint32_t g_last_tel_seq;
static int g_have_tel;
static int g_torn; /* a reset cut a frame: one decode error is the protocol's */
static uint32_t g_input; /* stamps g_received: (type, seq) the firmware read in this input */
static uint32_t g_received[256][256];
static uint32_t g_ms;    /* virtual time run in this input */
static uint64_t g_out_hash, g_out_len; /* every byte the board sent (the boot check) */

/* ---- reach (inputs that hit each; printed at exit) ---------------------------------- */

typedef struct {
    uint8_t answered[256], nacked[256], nack_err[64];
    uint8_t state[4], trial_mode[3], end_reason[8], event[16], decided[8], reset[8];
    uint8_t policy_flash, rx_overflow, tx_dropped, retried;
} reach_t;
static reach_t g_hit;     /* this input */
static struct {
    uint64_t answered[256], nacked[256], nack_err[64];
    uint64_t state[4], trial_mode[3], end_reason[8], event[16], decided[8], reset[8];
    uint64_t policy_flash, rx_overflow, tx_dropped, retried;
    uint64_t inputs;
    uint64_t ms, uploads, boots, records; /* work: virtual ms, UPLOAD records, boots, records */
} g_reach;
static uint32_t g_uploads, g_resets, g_boots, g_records;
static uint64_t g_torn_crc_passed; /* torn heads (a reset mid-frame) whose CRC-16 matched by chance */
static int g_counting = 1;
static int g_check_boot;
static int g_trace; /* PDFS_FUZZ_TRACE=1: print every device frame (for reading one input) */

static void hash_byte(uint8_t b)
{
    g_out_hash = (g_out_hash ^ b) * 1099511628211ull;
    g_out_len++;
}

static void host_frame(const host_frame_t *f)
{
    if (g_trace) {
        fprintf(stderr, "t=%u ms  0x%02x seq %u len %u:", fz_time_ms(), f->type, f->seq, f->len);
        for (unsigned j = 0; j < f->len && j < 12u; j++) {
            fprintf(stderr, " %02x", f->payload[j]);
        }
        fprintf(stderr, "\n");
    }
    if (f->type < 0x80u || f->type > 0x8Fu || f->ver != PDFS_PROTO_VERSION) {
        abort();
    }
    switch (f->type) {
    case PDFS_MSG_ACK:
    case PDFS_MSG_NACK:
    case PDFS_MSG_INFO:
    case PDFS_MSG_PARAM_VALUE:
    case PDFS_MSG_HEALTH:
        /* payload bytes 0, 1: the request's type and seq */
        if (f->len < 2u || g_received[f->payload[0]][f->payload[1]] != g_input) {
            abort(); /* a reply to nothing the board read */
        }
        if (f->type == PDFS_MSG_NACK) {
            g_hit.nacked[f->payload[0]] = 1;
            if (f->len >= 3u) {
                g_hit.nack_err[f->payload[2] & 63u] = 1;
            }
        } else {
            g_hit.answered[f->payload[0]] = 1;
        }
        break;
    case PDFS_MSG_TELEMETRY: {
        /* protocol.md TELEMETRY: the length, tel_seq at 4, state at 41, flags at 42 */
        if (f->len != PDFS_LEN_TELEMETRY) {
            abort();
        }
        const uint32_t tel_seq = pdfs_msg_rd_u32(f->payload + 4);
        const uint8_t state = f->payload[41];
        const uint16_t flags = pdfs_msg_rd_u16(f->payload + 42);
        if (g_have_tel && tel_seq <= g_last_tel_seq && tel_seq != 0u) {
            abort(); /* tel_seq only grows within one boot */
        }
        g_last_tel_seq = tel_seq;
        g_have_tel = 1;
        g_hit.state[state & 3u] = 1;
        if (state == PDFS_STATE_TRIAL) {
            const unsigned mode = (flags & PDFS_FLAG_MODE_HOST) != 0u      ? 1u
                                  : (flags & PDFS_FLAG_MODE_ONBOARD) != 0u ? 2u
                                                                           : 0u;
            g_hit.trial_mode[mode] = 1;
        }
        break;
    }
    case PDFS_MSG_EVENT:
        if (f->len >= 5u) {
            g_hit.event[f->payload[4] & 15u] = 1;
            if (f->payload[4] == PDFS_EVT_BOOT) {
                g_have_tel = 0; /* a reset: the sequence restarts */
            }
            if (f->payload[4] == PDFS_EVT_TRIAL_ENDED && f->len >= 10u) {
                g_hit.end_reason[f->payload[6] & 7u] = 1; /* the value's low byte */
            }
        }
        break;
    case PDFS_MSG_CYCLE:
        if (f->len >= 7u) {
            g_hit.decided[f->payload[6] & 7u] = 1;
        }
        break;
    default:
        break;
    }
}

static void host_closed(int rc, const host_frame_t *f)
{
    const int torn = g_torn;
    g_torn = 0;
    if (rc == 1 && torn) {
        /* the head a reset cut off passed the CRC-16 by chance: cut on a COBS block boundary,
         * its last two bytes happened to be the CRC of the rest (once in 65,536 such cuts; the
         * fuzzer finds them, firmware/fuzz/regressions/). Not a frame the board sent: a host
         * counts it as a bad message when its length or type is wrong for what it claims to be
         * (protocol.md, Framing), and nothing of it is checked here */
        g_torn_crc_passed++;
        if (g_trace) {
            fprintf(stderr, "t=%u ms  a torn head that passes the CRC (0x%02x, len %u)\n", fz_time_ms(),
                    f->type, f->len);
        }
    } else if (rc == 1) {
        host_frame(f);
    } else if (!torn) { /* not the frame a reset cut off (ended by the boot's lone delimiter) */
        if (g_trace) {
            fprintf(stderr, "t=%u ms  a corrupt frame\n", fz_time_ms());
        }
        abort(); /* the device emitted a corrupt frame */
    }
}

void fz_tx_sink(const uint8_t *b, size_t n)
{
    if (g_check_boot) {
        for (size_t i = 0; i < n; i++) {
            hash_byte(b[i]);
        }
    }
    host_feed(&g_host, b, n, host_closed);
}

static void board_closed(int rc, const host_frame_t *f)
{
    if (rc == 1) {
        g_received[f->type][f->seq] = g_input;
    }
}

void fz_rx_read_hook(const uint8_t *b, size_t n)
{
    host_feed(&g_board, b, n, board_closed);
}

void fz_boot_hook(int reason)
{
    if (g_trace) {
        fprintf(stderr, "boot, reason %d\n", reason);
    }
    memset(&g_board, 0, sizeof g_board); /* pdfs_app_init starts the firmware's decoder afresh */
    /* a reset while a frame was half-way out: the host sees its bytes end in one error
     * (protocol.md, Framing) */
    g_torn = host_mid_frame(&g_host);
    g_hit.reset[reason & 7] = 1;
    g_boots++;
}

/* ---- sending ---------------------------------------------------------------------------- */

static void send_body(uint8_t ver, uint8_t type, uint8_t seq, const uint8_t *p, size_t len,
                      bool bad_crc)
{
    uint8_t body[PDFS_FRAME_MAX_BODY];
    uint8_t wire[PDFS_FRAME_MAX_WIRE];
    body[0] = ver;
    body[1] = type;
    body[2] = seq;
    if (len > 0u) {
        memcpy(body + 3, p, len);
    }
    const uint16_t crc = (uint16_t)(crc16(body, len + 3u) ^ (bad_crc ? 0x0100u : 0u));
    body[len + 3u] = (uint8_t)crc;
    body[len + 4u] = (uint8_t)(crc >> 8);
    fz_rx(wire, host_encode(body, len + 5u, wire), false);
}

static void send_frame(uint8_t type, uint8_t seq, const uint8_t *p, size_t len)
{
    send_body(PDFS_PROTO_VERSION, type, seq, p, len, false);
}

static void run_ms(uint32_t ms)
{
    if (ms > MAX_MS - g_ms) {
        ms = MAX_MS - g_ms;
    }
    g_ms += ms;
    fz_advance_ms(ms);
}

/* POLICY_BEGIN, CHUNKs and COMMIT of the compiled-in blob; flags as in the header comment */
static void upload(uint8_t flags, uint8_t seq, uint8_t pos)
{
    static const uint32_t CHUNK[4] = {PDFS_LEN_POLICY_CHUNK_MAX - 4u, 128u, 61u, 16u};
    static uint8_t blob[PDFS_POLICY_MAX_BYTES];
    const uint32_t size = pdfs_policy_default_blob_len;
    memcpy(blob, pdfs_policy_default_blob, size);
    if (flags & 0x04u) {
        /* one byte changed (bit (seq & 7) flipped): any header byte (pos 0-63) or one of 64
         * payload bytes; the blob's own CRC-32 then fails, or (pos bit 7) is made right again
         * so that the checks behind it (spec, values, hash) see the change too */
        const uint32_t idx = pos & 0x7Fu;
        const uint32_t at = idx < PDFS_POLICY_HEADER_SIZE
                                ? idx
                                : PDFS_POLICY_HEADER_SIZE +
                                      ((idx - PDFS_POLICY_HEADER_SIZE) * 107u) % (size - 4u - PDFS_POLICY_HEADER_SIZE);
        blob[at] ^= (uint8_t)(1u << (seq & 7u));
        if (pos & 0x80u) {
            pdfs_msg_wr_u32(blob + size - 4u, crc32(blob, size - 4u));
        }
    }
    const uint32_t chunk = CHUNK[flags & 3u];
    const uint32_t nchunks = (size + chunk - 1u) / chunk;
    const uint32_t skip = (flags & 0x40u) ? (uint32_t)pos % nchunks : nchunks;
    uint8_t p[PDFS_LEN_POLICY_CHUNK_MAX];
    pdfs_msg_wr_u32(p, size);
    /* the unchanged blob's CRC-32 is the same every time: computed once (it was a twentieth
     * of the run's time) */
    static uint32_t default_crc;
    static bool default_crc_known;
    if (!default_crc_known) {
        default_crc = crc32(pdfs_policy_default_blob, size);
        default_crc_known = true;
    }
    const uint32_t blob_crc = (flags & 0x04u) ? crc32(blob, size) : default_crc;
    pdfs_msg_wr_u32(p + 4, blob_crc ^ ((flags & 0x08u) ? 1u : 0u));
    send_frame(PDFS_MSG_POLICY_BEGIN, seq++, p, 8u);
    for (uint32_t k = 0; k < nchunks; k++) {
        if (k == skip) {
            /* the next chunk first (E_OFFSET, detail: where to resume), then resume */
            const uint32_t k2 = k + 1u < nchunks ? k + 1u : k;
            const uint32_t off2 = k2 * chunk;
            const uint32_t n2 = size - off2 < chunk ? size - off2 : chunk;
            pdfs_msg_wr_u32(p, off2);
            memcpy(p + 4, blob + off2, n2);
            send_frame(PDFS_MSG_POLICY_CHUNK, seq++, p, 4u + n2);
        }
        const uint32_t off = k * chunk;
        const uint32_t n = size - off < chunk ? size - off : chunk;
        pdfs_msg_wr_u32(p, off);
        memcpy(p + 4, blob + off, n);
        send_frame(PDFS_MSG_POLICY_CHUNK, seq++, p, 4u + n);
    }
    if (!(flags & 0x80u)) {
        fz_flash_fail_next((flags & 0x10u) ? 1 : 0, (flags & 0x20u) ? 1 : 0);
        send_frame(PDFS_MSG_POLICY_COMMIT, seq, NULL, 0u);
        fz_flash_fail_next(0, 0);
    }
}

/* a [type][seq][len][payload] record at data + i; returns the bytes it took */
static size_t frame_record(const uint8_t *data, size_t size, size_t i, uint8_t ver, bool bad_crc)
{
    if (i + 3u > size) {
        return size - i;
    }
    const uint8_t type = data[i], seq = data[i + 1];
    size_t len = data[i + 2];
    i += 3u;
    if (len > size - i) {
        len = size - i;
    }
    if (len > PDFS_FRAME_MAX_PAYLOAD) {
        len = PDFS_FRAME_MAX_PAYLOAD;
    }
    send_body(ver, type, seq, data + i, len, bad_crc);
    return 3u + len;
}

static void run_input(const uint8_t *data, size_t size)
{
    g_input++;
    memset(&g_host, 0, sizeof g_host);
    memset(&g_board, 0, sizeof g_board);
    g_have_tel = 0;
    g_torn = 0;
    g_last_tel_seq = 0;
    g_ms = 0;
    g_uploads = g_resets = g_boots = g_records = 0;
    g_out_hash = 14695981039346656037ull;
    g_out_len = 0;
    memset(&g_hit, 0, sizeof g_hit);
    g_hit.reset[HAL_RESET_POWER_ON] = 1;

    size_t i = 0;
    while (i < size) {
        const uint8_t k = data[i++];
        const unsigned op = k & 15u;
        const size_t left = size - i;
        switch (op) {
        case OP_RAW: {
            size_t len = left > 0u ? data[i++] : 0u;
            if (len > size - i) {
                len = size - i;
            }
            fz_rx(data + i, len, false);
            i += len;
            break;
        }
        case OP_BURST: {
            if (left < 2u) {
                i = size;
                break;
            }
            const unsigned reps = 1u + (data[i] & 15u);
            size_t len = data[i + 1];
            i += 2u;
            if (len > size - i) {
                len = size - i;
            }
            for (unsigned r = 0; r < reps; r++) {
                fz_rx(data + i, len, true);
            }
            i += len;
            break;
        }
        case OP_UPLOAD:
            if (left < 3u) {
                i = size;
                break;
            }
            if (g_uploads < MAX_UPLOADS) {
                upload(data[i], data[i + 1], data[i + 2]);
                g_uploads++;
            }
            i += 3u;
            break;
        case OP_TIME:
            if (left < 2u) {
                i = size;
                break;
            }
            run_ms(((uint32_t)data[i] | ((uint32_t)data[i + 1] << 8)) % 1024u);
            i += 2u;
            break;
        case OP_SENSOR:
            if (left < 1u) {
                break;
            }
            fz_sensor_fault(data[i] & 1, (data[i] >> 1) % 3);
            i++;
            break;
        case OP_RESET:
            if (left < 1u) {
                break;
            }
            if (g_resets < MAX_RESETS) {
                fz_reset(data[i] % 7);
                g_resets++;
            }
            i++;
            break;
        case OP_STALL:
            if (left < 1u) {
                break;
            }
            fz_stall_ms(10u * data[i]);
            i++;
            break;
        case OP_VERSION:
            if (left < 1u) {
                break;
            }
            i++;
            i += frame_record(data, size, i, data[i - 1], false);
            break;
        case OP_BADCRC:
            i += frame_record(data, size, i, PDFS_PROTO_VERSION, true);
            break;
        default: /* OP_CMD and 10-15 */
            i += frame_record(data, size, i, PDFS_PROTO_VERSION, false);
            break;
        }
        run_ms(DT_MS[k >> 4]);
        g_records++;
        g_hit.state[g_pdfs_app.ctl.state & 3u] = 1;
        if (g_pdfs_app.ctl.policy.source == PDFS_POLICY_SRC_FLASH) {
            g_hit.policy_flash = 1;
        }
    }
    fz_poll();
    fz_tx_flush(); /* the rest of the board's output, checked like the rest */
    if (g_pdfs_app.ctl.policy.source == PDFS_POLICY_SRC_FLASH) {
        g_hit.policy_flash = 1;
    }
    for (unsigned kind = 0; kind < PDFS_LINK_TX_KINDS; kind++) {
        if (g_pdfs_app.link.tx_dropped[kind] != 0u) {
            g_hit.tx_dropped = 1;
        }
    }
    g_hit.rx_overflow = fz_rx_lost_total() != 0u;
    g_hit.retried = g_pdfs_app.cmd.retry.retries != 0u;
}

#define ADD(field, n)                                                                          \
    for (size_t j_ = 0; j_ < (n); j_++) {                                                      \
        g_reach.field[j_] += g_hit.field[j_];                                                  \
    }

static void count_reach(void)
{
    ADD(answered, 256) ADD(nacked, 256) ADD(nack_err, 64) ADD(state, 4) ADD(trial_mode, 3)
    ADD(end_reason, 8) ADD(event, 16) ADD(decided, 8) ADD(reset, 8)
    g_reach.policy_flash += g_hit.policy_flash;
    g_reach.rx_overflow += g_hit.rx_overflow;
    g_reach.tx_dropped += g_hit.tx_dropped;
    g_reach.retried += g_hit.retried;
    g_reach.inputs++;
    g_reach.ms += g_ms;
    g_reach.uploads += g_uploads;
    g_reach.boots += g_boots;
    g_reach.records += g_records;
}

static uint64_t state_hash(void)
{
    const uint8_t *p = (const uint8_t *)&g_pdfs_app;
    uint64_t h = 14695981039346656037ull;
    for (size_t j = 0; j < sizeof g_pdfs_app; j++) {
        h = (h ^ p[j]) * 1099511628211ull;
    }
    return h;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_snapshot_restore();
    run_input(data, size);
    if (g_counting) {
        count_reach();
    }
    if (g_check_boot) {
        const uint64_t out = g_out_hash, len = g_out_len, st = state_hash();
        fz_power_on();
        if (!fz_snapshot_equal()) {
            abort(); /* a restored snapshot is not what a power-on gives */
        }
        run_input(data, size);
        if (g_out_hash != out || g_out_len != len || state_hash() != st) {
            abort(); /* the same input from a real boot behaved differently */
        }
    }
    return 0;
}

static void print_row(const char *name, const uint64_t *v, size_t n)
{
    fprintf(stderr, "  %-11s", name);
    for (size_t j = 0; j < n; j++) {
        fprintf(stderr, " %llu", (unsigned long long)v[j]);
    }
    fprintf(stderr, "\n");
}

static void print_reach(void)
{
    static const char *const CMD[] = {"?", "HELLO", "PING", "SET_GAIT", "SET_ACTION",
                                      "START_TRIAL", "STOP", "POS_FIX", "PARAM_GET",
                                      "PARAM_SET", "POLICY_BEGIN", "POLICY_CHUNK",
                                      "POLICY_COMMIT", "POLICY_REVERT", "REBOOT", "?",
                                      "GET_HEALTH"};
    fprintf(stderr, "fuzz_commands reach: of %llu inputs, how many hit each\n",
            (unsigned long long)g_reach.inputs);
    fprintf(stderr, "  %-14s %10s %10s\n", "command", "answered", "NACKed");
    for (unsigned t = 1; t <= 0x10u; t++) {
        if (CMD[t][0] != '?') {
            fprintf(stderr, "  %-14s %10llu %10llu\n", CMD[t],
                    (unsigned long long)g_reach.answered[t], (unsigned long long)g_reach.nacked[t]);
        }
    }
    uint64_t other = 0;
    for (unsigned t = 0x11u; t < 256u; t++) {
        other += g_reach.nacked[t];
    }
    fprintf(stderr, "  %-14s %10s %10llu\n", "other types", "-", (unsigned long long)other);
    print_row("NACK codes", g_reach.nack_err, 24); /* protocol.md error codes 0-23 */
    print_row("state", g_reach.state, 4);          /* IDLE TRIAL RAMP_DOWN FAULT */
    print_row("trial mode", g_reach.trial_mode, 3); /* open loop, host, onboard */
    print_row("trial end", g_reach.end_reason, 5);  /* horizon stop host_timeout imu power */
    print_row("events", g_reach.event, 11);         /* protocol.md event codes 0-10 */
    print_row("decided_by", g_reach.decided, 5);    /* onboard host open_loop stale late */
    print_row("boots", g_reach.reset, 6); /* power-on watchdog software pin brown-out unknown */
    fprintf(stderr, "  flash policy active %llu, RX overflow %llu, TX dropped %llu, retries %llu\n",
            (unsigned long long)g_reach.policy_flash, (unsigned long long)g_reach.rx_overflow,
            (unsigned long long)g_reach.tx_dropped, (unsigned long long)g_reach.retried);
    fprintf(stderr, "  torn frames passing the CRC %llu\n", (unsigned long long)g_torn_crc_passed);
    const double n = g_reach.inputs > 0u ? (double)g_reach.inputs : 1.0;
    fprintf(stderr, "  per input: %.1f records, %.0f virtual ms, %.2f uploads, %.2f boots\n",
            (double)g_reach.records / n, (double)g_reach.ms / n, (double)g_reach.uploads / n,
            (double)g_reach.boots / n);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    const char *check = getenv("PDFS_FUZZ_CHECK_BOOT");
    g_check_boot = check != NULL && check[0] == '1';
    const char *trace = getenv("PDFS_FUZZ_TRACE");
    g_trace = trace != NULL && trace[0] == '1';
    fz_power_on();
    fz_snapshot_save();
    crc16_init();
    crc32_init();
    atexit(print_reach);
    return 0;
}
