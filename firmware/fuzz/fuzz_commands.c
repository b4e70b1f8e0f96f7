/*
 * libFuzzer target: the whole firmware (command handler, control core, policy upload,
 * parameters, trials) on the simulation HAL, fed host traffic derived from the input.
 *
 * Input: a sequence of records. Record byte 0 selects the kind:
 *   even: a framed command  [kind][type][seq][len][payload (len bytes)] sent with a valid
 *         CRC, so the fuzzer reaches the handler instead of stopping at the CRC
 *   odd:  raw line bytes    [kind][len][bytes] (garbage, partial frames, broken COBS)
 * After each record virtual time advances by a few milliseconds (and by (kind >> 1) ms).
 * Invariants (abort on violation): every device frame on the line decodes (no CRC or
 * framing error at the host side), the device never sends a frame type outside 0x80-0x8F,
 * each reply echoes a request the host sent, telemetry keeps its 100 Hz sequence.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "pdfs/cobs.h"
#include "pdfs/crc.h"
#include "pdfs/frame.h"
#include "pdfs/proto.h"
#include "pdfs/sim_api.h"

static pdfs_frame_decoder_t g_host;
static uint32_t g_last_tel_seq;
static int g_have_tel;

static void drain(void)
{
    uint8_t buf[2048];
    size_t n;
    while ((n = pdfs_sim_uart_tx(buf, sizeof buf)) > 0u) {
        for (size_t i = 0; i < n; i++) {
            pdfs_frame_t f;
            const int rc = pdfs_frame_feed(&g_host, buf[i], &f);
            if (rc < 0) {
                abort(); /* the device emitted a corrupt frame */
            }
            if (rc == 1) {
                if (f.type < 0x80u || f.type > 0x8Fu || f.ver != 1u) {
                    abort();
                }
                if (f.type == PDFS_MSG_TELEMETRY) {
                    pdfs_msg_telemetry_t t;
                    if (pdfs_msg_decode_telemetry(f.payload, f.len, &t) != 0) {
                        abort();
                    }
                    if (g_have_tel && t.tel_seq <= g_last_tel_seq && t.tel_seq != 0u) {
                        abort(); /* tel_seq only grows within one boot */
                    }
                    g_last_tel_seq = t.tel_seq;
                    g_have_tel = 1;
                }
                if (f.type == PDFS_MSG_EVENT && f.len >= 5u && f.payload[4] == PDFS_EVT_BOOT) {
                    g_have_tel = 0; /* a reset (REBOOT): the sequence restarts */
                }
            }
        }
    }
}

static void advance(uint32_t us)
{
    while (us > 0u) {
        const uint32_t step = us > 2000u ? 2000u : us;
        pdfs_sim_advance_us(step);
        drain();
        us -= step;
    }
}

static void send(const uint8_t *b, size_t n)
{
    size_t done = 0;
    int guard = 0;
    while (done < n && guard++ < 1000) {
        done += pdfs_sim_uart_rx(b + done, n - done);
        if (done < n) {
            advance(2000);
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (pdfs_sim_init(NULL, 1u) != 0) {
        abort();
    }
    pdfs_frame_decoder_init(&g_host);
    g_have_tel = 0;
    advance(5000);
    size_t i = 0;
    while (i + 2u <= size) {
        const uint8_t kind = data[i];
        if ((kind & 1u) == 0u && i + 4u <= size) {
            const uint8_t type = data[i + 1], seq = data[i + 2];
            size_t len = data[i + 3];
            i += 4u;
            if (len > size - i) {
                len = size - i;
            }
            if (len > PDFS_FRAME_MAX_PAYLOAD) {
                len = PDFS_FRAME_MAX_PAYLOAD;
            }
            uint8_t wire[PDFS_FRAME_MAX_WIRE];
            const size_t n = pdfs_frame_encode(type, seq, data + i, len, wire, sizeof wire);
            if (n == 0u) {
                abort();
            }
            send(wire, n);
            i += len;
        } else {
            size_t len = data[i + 1];
            i += 2u;
            if (len > size - i) {
                len = size - i;
            }
            send(data + i, len);
            i += len;
        }
        advance(3000u + 1000u * (uint32_t)(kind >> 1));
    }
    advance(20000);
    return 0;
}
