/* Reply memory for host retries; see pdfs/retry.h. */
#include "pdfs/retry.h"

#include <string.h>

#include "pdfs/crc.h"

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
    const uint8_t head[3] = {f->ver, f->type, f->seq};
    const uint16_t crc = pdfs_crc16_ccitt(head, sizeof head);
    return pdfs_crc16_ccitt_update(crc, f->payload, f->len);
}

const pdfs_retry_slot_t *pdfs_retry_find(const pdfs_retry_cache_t *c, const pdfs_frame_t *f,
                                         uint32_t now_us)
{
    if (!pdfs_retry_remembered_type(f->type)) {
        return NULL;
    }
    /* the key (a CRC of the whole body) only once a slot matches the cheap fields: a new
     * command (a new seq) almost never does, so most frames pay no CRC here */
    bool have_key = false;
    uint16_t key = 0u;
    for (unsigned i = 0; i < PDFS_RETRY_SLOTS; i++) {
        const pdfs_retry_slot_t *s = &c->slot[i];
        if (!s->used || s->type != f->type || s->seq != f->seq || s->len != f->len ||
            (uint32_t)(now_us - s->t_us) > PDFS_RETRY_WINDOW_US) {
            continue;
        }
        if (!have_key) {
            key = pdfs_retry_key(f);
            have_key = true;
        }
        if (s->crc == key) {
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
