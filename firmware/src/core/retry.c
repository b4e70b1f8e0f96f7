/* Reply memory for host retries; see pdfs/retry.h. */
#include "pdfs/retry.h"

#include <string.h>

bool pdfs_retry_remembered_type(uint8_t type)
{
    switch (type) {
    case PDFS_MSG_SET_GAIT:
    case PDFS_MSG_SET_ACTION:
    case PDFS_MSG_START_TRIAL:
    case PDFS_MSG_STOP:
    case PDFS_MSG_PARAM_SET:
    case PDFS_MSG_POLICY_BEGIN:
    case PDFS_MSG_POLICY_CHUNK:
    case PDFS_MSG_POLICY_COMMIT:
    case PDFS_MSG_POLICY_REVERT:
    case PDFS_MSG_REBOOT:
        return true;
    default:
        return false;
    }
}

uint16_t pdfs_retry_key(const pdfs_frame_t *f)
{
    /* the CRC-16 of ver, type, seq and payload is the frame's own CRC, which the decoder
     * checked and kept: no second pass over the payload (every POLICY_CHUNK is stored) */
    return f->crc;
}

const pdfs_retry_slot_t *pdfs_retry_find(const pdfs_retry_cache_t *c, const pdfs_frame_t *f,
                                         uint32_t now_us)
{
    if (!pdfs_retry_remembered_type(f->type)) {
        return NULL;
    }
    const uint16_t key = pdfs_retry_key(f);
    for (unsigned i = 0; i < PDFS_RETRY_SLOTS; i++) {
        const pdfs_retry_slot_t *s = &c->slot[i];
        if (s->used && s->type == f->type && s->seq == f->seq && s->len == f->len &&
            s->crc == key && (uint32_t)(now_us - s->t_us) <= PDFS_RETRY_WINDOW_US) {
            return s;
        }
    }
    return NULL;
}

void pdfs_retry_store(pdfs_retry_cache_t *c, const pdfs_frame_t *f, uint32_t now_us,
                      uint8_t reply_type, const uint8_t *reply, uint8_t reply_len)
{
    if (!pdfs_retry_remembered_type(f->type) || reply_len > PDFS_RETRY_REPLY_MAX) {
        return;
    }
    pdfs_retry_slot_t *s = &c->slot[c->next];
    c->next = (uint8_t)((c->next + 1u) % PDFS_RETRY_SLOTS);
    s->used = true;
    s->type = f->type;
    s->seq = f->seq;
    s->len = f->len;
    s->crc = pdfs_retry_key(f);
    s->t_us = now_us;
    s->reply_type = reply_type;
    s->reply_len = reply_len;
    if (reply_len > 0u) {
        memcpy(s->reply, reply, reply_len);
    }
}
