/*
 * libFuzzer target: the frame decoder and COBS on arbitrary bytes. Invariants checked
 * (abort on violation): the decoder never yields a frame whose re-encoding fails or differs
 * on decode; counters account for every closed frame; COBS decode output re-encodes to a
 * valid decoding of the same bytes.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "pdfs/cobs.h"
#include "pdfs/crc.h"
#include "pdfs/frame.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    pdfs_frame_decoder_t d;
    pdfs_frame_decoder_init(&d);
    uint32_t closed = 0;
    for (size_t i = 0; i < size; i++) {
        pdfs_frame_t f;
        const int rc = pdfs_frame_feed(&d, data[i], &f);
        if (rc != 0) {
            closed++;
        }
        if (rc == 1) {
            if (f.len > PDFS_FRAME_MAX_PAYLOAD) {
                abort();
            }
            /* the CRC the frame keeps (the retry key) is its body's */
            const uint8_t head[3] = {f.ver, f.type, f.seq};
            if (pdfs_crc16_ccitt_update(pdfs_crc16_ccitt(head, 3u), f.payload, f.len) != f.crc) {
                abort();
            }
            uint8_t wire[PDFS_FRAME_MAX_WIRE];
            const size_t n = pdfs_frame_encode(f.type, f.seq, f.payload, f.len, wire, sizeof wire);
            if (n == 0u || wire[n - 1u] != 0u) {
                abort();
            }
            pdfs_frame_t g;
            if (pdfs_frame_decode(wire, n - 1u, &g) != 0 || g.len != f.len || g.type != f.type ||
                g.seq != f.seq || memcmp(g.payload, f.payload, f.len) != 0) {
                abort();
            }
        }
    }
    if (d.stats.frames_ok + d.stats.crc_errors + d.stats.framing_errors != closed) {
        abort();
    }
    /* COBS alone */
    static uint8_t out[4096], enc[4200], back[4096];
    const size_t in_n = size < 4096u ? size : 4096u;
    const int m = pdfs_cobs_decode(data, in_n, out, sizeof out);
    if (m >= 0) {
        const size_t e = pdfs_cobs_encode(out, (size_t)m, enc, sizeof enc);
        if (e == 0u || memchr(enc, 0, e) != NULL) {
            abort();
        }
        if (pdfs_cobs_decode(enc, e, back, sizeof back) != m || memcmp(back, out, (size_t)m) != 0) {
            abort();
        }
    }
    return 0;
}
