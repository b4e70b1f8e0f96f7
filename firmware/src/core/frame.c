/* Protocol v1 framing: COBS + CRC-16 body; see pdfs/frame.h. */
#include "pdfs/frame.h"

#include <string.h>

#include "pdfs/crc.h"

void pdfs_frame_decoder_init(pdfs_frame_decoder_t *d)
{
    memset(d, 0, sizeof *d);
}

int pdfs_frame_decode(const uint8_t *enc, size_t n, pdfs_frame_t *out)
{
    uint8_t body[PDFS_FRAME_MAX_BODY];
    const int len = pdfs_cobs_decode(enc, n, body, sizeof body);
    if (len < (int)PDFS_FRAME_MIN_BODY) {
        return PDFS_E_FRAMING; /* COBS error (negative) or too short */
    }
    const size_t blen = (size_t)len;
    const uint16_t want = (uint16_t)(body[blen - 2u] | ((uint16_t)body[blen - 1u] << 8));
    if (pdfs_crc16_ccitt(body, blen - 2u) != want) {
        return PDFS_E_CRC;
    }
    out->ver = body[0];
    out->type = body[1];
    out->seq = body[2];
    out->len = (uint8_t)(blen - 5u);
    out->crc = want;
    memcpy(out->payload, body + 3, blen - 5u);
    return 0;
}

int pdfs_frame_feed(pdfs_frame_decoder_t *d, uint8_t byte, pdfs_frame_t *out)
{
    if (byte != 0u) {
        if (d->n < sizeof d->buf) {
            d->buf[d->n++] = byte;
        } else {
            d->overflow = true;
        }
        return 0;
    }
    /* delimiter: close the frame */
    const uint16_t n = d->n;
    const bool overflow = d->overflow;
    d->n = 0;
    d->overflow = false;
    if (n == 0u && !overflow) {
        return 0;
    }
    int rc = overflow ? PDFS_E_FRAMING : pdfs_frame_decode(d->buf, n, out);
    if (rc == 0) {
        d->stats.frames_ok++;
        return 1;
    }
    if (rc == PDFS_E_CRC) {
        d->stats.crc_errors++;
    } else {
        d->stats.framing_errors++;
    }
    return rc;
}

size_t pdfs_frame_encode(uint8_t type, uint8_t seq, const uint8_t *payload, size_t len,
                         uint8_t *out, size_t cap)
{
    uint8_t body[PDFS_FRAME_MAX_BODY];
    if (len > PDFS_FRAME_MAX_PAYLOAD || (len > 0u && payload == NULL)) {
        return 0;
    }
    body[0] = PDFS_PROTO_VERSION;
    body[1] = type;
    body[2] = seq;
    if (len > 0u) {
        memcpy(body + 3, payload, len);
    }
    const uint16_t crc = pdfs_crc16_ccitt(body, len + 3u);
    body[len + 3u] = (uint8_t)(crc & 0xFFu);
    body[len + 4u] = (uint8_t)(crc >> 8);
    if (cap < 1u) {
        return 0;
    }
    const size_t enc = pdfs_cobs_encode(body, len + 5u, out, cap - 1u);
    if (enc == 0u) {
        return 0;
    }
    out[enc] = 0u;
    return enc + 1u;
}
