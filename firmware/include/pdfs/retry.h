/*
 * Host retries (protocol.md "Retries"): a host that gets no reply sends the same frame again
 * with the same seq. The board remembers the last PDFS_RETRY_SLOTS commands that change
 * something, each with the reply it sent; a frame equal to one of them (type, seq, length and
 * CRC-16 of the body) that arrives within PDFS_RETRY_WINDOW_US of it is a retry: the board
 * sends the remembered reply again and does not act a second time. Commands without an
 * effect (HELLO, PING, PARAM_GET) are answered afresh and not remembered; POS_FIX has no
 * reply and is never retried.
 */
#ifndef PDFS_RETRY_H
#define PDFS_RETRY_H

#include <stdbool.h>
#include <stdint.h>

#include "pdfs/err.h"
#include "pdfs/frame.h"
#include "pdfs/proto.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef PDFS_RETRY_SLOTS
#define PDFS_RETRY_SLOTS 4u
#endif
#define PDFS_RETRY_WINDOW_US 2000000u
/* the longest reply remembered: PARAM_VALUE and NACK (INFO answers HELLO, never remembered) */
#define PDFS_RETRY_REPLY_MAX PDFS_LEN_PARAM_VALUE
PDFS_STATIC_ASSERT(PDFS_LEN_NACK <= PDFS_RETRY_REPLY_MAX && PDFS_LEN_ACK <= PDFS_RETRY_REPLY_MAX,
                   "every remembered reply fits its slot");
PDFS_STATIC_ASSERT(PDFS_RETRY_SLOTS >= 1u && PDFS_RETRY_SLOTS <= 255u, "slot index is a u8");

typedef struct {
    bool used;
    uint8_t type, seq, len;
    uint16_t crc;        /* CRC-16 of the request body (ver type seq payload) */
    uint32_t t_us;       /* when it was handled */
    uint8_t reply_type;
    uint8_t reply_len;
    uint8_t reply[PDFS_RETRY_REPLY_MAX];
} pdfs_retry_slot_t;

typedef struct {
    pdfs_retry_slot_t slot[PDFS_RETRY_SLOTS];
    uint8_t next;        /* the slot the next command overwrites */
    uint32_t retries;    /* retries answered from a slot */
} pdfs_retry_cache_t;

/* Whether frames of this type are remembered (commands with an effect and a reply). */
bool pdfs_retry_remembered_type(uint8_t type);
/* CRC-16 of a frame's body without its CRC field (the key of a slot): f->crc, which
 * pdfs_frame_decode sets (a frame built by hand must set it to pdfs_crc16_ccitt of its
 * ver, type, seq and payload). */
uint16_t pdfs_retry_key(const pdfs_frame_t *f);
/* The slot of an earlier, equal frame handled within the window; NULL if f is new. */
const pdfs_retry_slot_t *pdfs_retry_find(const pdfs_retry_cache_t *c, const pdfs_frame_t *f,
                                         uint32_t now_us);
/* Remember f and its reply (payload of reply_len <= PDFS_RETRY_REPLY_MAX bytes). */
void pdfs_retry_store(pdfs_retry_cache_t *c, const pdfs_frame_t *f, uint32_t now_us,
                      uint8_t reply_type, const uint8_t *reply, uint8_t reply_len);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_RETRY_H */
