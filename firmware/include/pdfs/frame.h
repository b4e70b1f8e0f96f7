/*
 * Protocol v1 framing (docs/protocol.md, "Framing"):
 *   wire = COBS(body) 0x00,  body = ver:u8 type:u8 seq:u8 payload[0..240] crc:u16 (LE)
 * crc = CRC-16/CCITT-FALSE over ver..payload.
 *
 * The decoder is a byte-fed state machine (pySerial Packetizer style): feed it bytes as
 * they arrive, in any split; it reports a frame on each delimiter that closes a valid one
 * and counts everything it drops. It holds no pointers into caller memory.
 */
#ifndef PDFS_FRAME_H
#define PDFS_FRAME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pdfs/cobs.h"
#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_PROTO_VERSION 2u
#define PDFS_FRAME_MAX_PAYLOAD 240u
#define PDFS_FRAME_MIN_BODY 5u
#define PDFS_FRAME_MAX_BODY (PDFS_FRAME_MAX_PAYLOAD + 5u)            /* 245 */
#define PDFS_FRAME_MAX_ENCODED PDFS_COBS_MAX_ENCODED(PDFS_FRAME_MAX_BODY) /* 246 */
#define PDFS_FRAME_MAX_WIRE (PDFS_FRAME_MAX_ENCODED + 1u)              /* + delimiter */
/* wire bytes of a frame with an n-byte payload (n <= 240: COBS adds exactly one byte) */
#define PDFS_FRAME_WIRE_SIZE(n) ((n) + 5u + 2u)

typedef struct {
    uint8_t ver;
    uint8_t type;
    uint8_t seq;
    uint8_t len;  /* payload length */
    uint16_t crc; /* the body's CRC-16 as received, checked by the decoder (the retry key) */
    uint8_t payload[PDFS_FRAME_MAX_PAYLOAD];
} pdfs_frame_t;

typedef struct {
    uint32_t frames_ok;      /* frames with a good length and CRC */
    uint32_t crc_errors;     /* COBS decoded, length ok, CRC wrong */
    uint32_t framing_errors; /* COBS error, body too short or too long */
} pdfs_frame_stats_t;

typedef struct {
    uint8_t buf[PDFS_FRAME_MAX_ENCODED];
    uint16_t n;
    bool overflow; /* more bytes than any valid frame since the last delimiter */
    pdfs_frame_stats_t stats;
} pdfs_frame_decoder_t;

void pdfs_frame_decoder_init(pdfs_frame_decoder_t *d);

/* Feed one byte. Returns 1 when it closed a valid frame (written to *out), 0 when no frame
 * is complete, PDFS_E_FRAMING or PDFS_E_CRC when it closed a frame that was dropped (and
 * counted). Empty frames (two delimiters in a row) are ignored silently. */
int pdfs_frame_feed(pdfs_frame_decoder_t *d, uint8_t byte, pdfs_frame_t *out);

/* Decode one complete encoded frame (without the delimiter), as the decoder does on a
 * delimiter: 0 and *out filled, or PDFS_E_FRAMING / PDFS_E_CRC. */
PDFS_MUST_CHECK int pdfs_frame_decode(const uint8_t *enc, size_t n, pdfs_frame_t *out);

/* Encode a frame with the given header and payload (len <= 240) into out, delimiter
 * included. Returns the wire length, or 0 if len is too large or cap too small. */
size_t pdfs_frame_encode(uint8_t type, uint8_t seq, const uint8_t *payload, size_t len,
                         uint8_t *out, size_t cap);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_FRAME_H */
