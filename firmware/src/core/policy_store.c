/* Active policy, upload, flash record; see pdfs/policy_store.h. */
#include "pdfs/policy_store.h"

#include <string.h>

#include "hal/hal.h"
#include "pdfs/crc.h"

PDFS_STATIC_ASSERT(PDFS_POLICY_MAX_BYTES + PDFS_POLICY_RECORD_HEADER <= HAL_FLASH_POLICY_SIZE,
                   "the largest policy record must fit the flash policy sector");
PDFS_STATIC_ASSERT(PDFS_POLICY_MAX_BYTES % 4u == 0u, "upload buffer in whole words");

static uint32_t g_upload[PDFS_POLICY_MAX_BYTES / 4u]; /* 4-byte aligned for pdfs_policy_load */

const uint8_t *pdfs_policy_store_buffer(void)
{
    return (const uint8_t *)g_upload;
}

static uint32_t rd32(const uint8_t *p)
{
    uint32_t v;
    memcpy(&v, p, sizeof v);
    return v;
}

/* A valid record in flash: 0 and *p filled; else a negative reason. */
static int load_flash(pdfs_policy_t *p)
{
    const uint8_t *base = hal_flash_policy_base();
    const uint32_t magic = rd32(base);
    const uint32_t len = rd32(base + 4);
    const uint32_t crc = rd32(base + 8);
    const uint32_t nlen = rd32(base + 12);
    if (magic != PDFS_POLICY_RECORD_MAGIC) {
        return PDFS_E_POLICY_MAGIC; /* absent (erased) or foreign */
    }
    if (nlen != ~len || len == 0u || len > PDFS_POLICY_MAX_BYTES) {
        return PDFS_E_POLICY_TRUNCATED;
    }
    if (pdfs_crc32(base + PDFS_POLICY_RECORD_HEADER, len) != crc) {
        return PDFS_E_POLICY_CRC;
    }
    return pdfs_policy_load(p, base + PDFS_POLICY_RECORD_HEADER, len);
}

static void use_compiled(pdfs_policy_store_t *s)
{
    pdfs_policy_t p;
    if (pdfs_policy_load(&p, pdfs_policy_default_blob, pdfs_policy_default_blob_len) == 0) {
        s->active = p;
        s->has_active = true;
        s->source = PDFS_POLICY_SRC_COMPILED;
    } else {
        s->has_active = false; /* a broken build: onboard trials are refused */
        s->source = PDFS_POLICY_SRC_NONE;
    }
}

void pdfs_policy_store_init(pdfs_policy_store_t *s)
{
    memset(s, 0, sizeof *s);
    pdfs_policy_t p;
    const int rc = load_flash(&p);
    if (rc == 0) {
        s->active = p;
        s->has_active = true;
        s->source = PDFS_POLICY_SRC_FLASH;
        return;
    }
    /* an erased sector (no magic) is the normal "nothing stored" case */
    s->flash_status = rc == PDFS_E_POLICY_MAGIC && rd32(hal_flash_policy_base()) == 0xFFFFFFFFu
                          ? 0
                          : rc;
    use_compiled(s);
}

void pdfs_policy_store_abort(pdfs_policy_store_t *s)
{
    s->open = false;
    s->size = s->next = s->crc32 = 0;
}

int pdfs_policy_store_check_size(uint32_t size)
{
    if (size > PDFS_POLICY_MAX_BYTES) {
        return PDFS_E_POLICY_TOO_LARGE;
    }
    if (size < PDFS_POLICY_HEADER_SIZE + 4u) {
        return PDFS_E_POLICY_TRUNCATED; /* not even a header and its CRC */
    }
    return 0;
}

int pdfs_policy_store_begin(pdfs_policy_store_t *s, uint32_t size, uint32_t crc32)
{
    const int rc = pdfs_policy_store_check_size(size);
    if (rc != 0) {
        return rc;
    }
    s->open = true;
    s->size = size;
    s->crc32 = crc32;
    s->next = 0;
    return 0;
}

int pdfs_policy_store_chunk(pdfs_policy_store_t *s, uint32_t offset, const uint8_t *data,
                            size_t n)
{
    if (!s->open) {
        return PDFS_E_STATE;
    }
    if (offset != s->next || n > s->size - s->next) {
        return PDFS_E_OFFSET;
    }
    memcpy((uint8_t *)g_upload + offset, data, n);
    s->next += (uint32_t)n;
    return 0;
}

static int write_record(const uint8_t *blob, uint32_t len, uint32_t crc, void (*kick)(void))
{
    int rc;
    if (kick != NULL) {
        kick();
    }
    if ((rc = hal_flash_policy_erase()) != 0) {
        return PDFS_E_FLASH;
    }
    if (kick != NULL) {
        kick();
    }
    /* blob first, padded to whole words with 0xFF (erased value) */
    const uint32_t whole = len & ~3u;
    if (whole > 0u && (rc = hal_flash_policy_write(PDFS_POLICY_RECORD_HEADER, blob, whole)) != 0) {
        return PDFS_E_FLASH;
    }
    if (whole < len) {
        uint8_t tail[4] = {0xFF, 0xFF, 0xFF, 0xFF};
        memcpy(tail, blob + whole, len - whole);
        if ((rc = hal_flash_policy_write(PDFS_POLICY_RECORD_HEADER + whole, tail, 4)) != 0) {
            return PDFS_E_FLASH;
        }
    }
    const uint32_t hdr[4] = {PDFS_POLICY_RECORD_MAGIC, len, crc, ~len};
    if ((rc = hal_flash_policy_write(0, hdr, sizeof hdr)) != 0) {
        return PDFS_E_FLASH;
    }
    return 0;
}

int pdfs_policy_store_commit(pdfs_policy_store_t *s, void (*kick)(void))
{
    if (!s->open) {
        return PDFS_E_STATE;
    }
    const uint32_t size = s->size, want_crc = s->crc32;
    const bool complete = s->next == size;
    pdfs_policy_store_abort(s); /* one commit per upload, whatever the result */
    if (!complete) {
        return PDFS_E_POLICY_TRUNCATED;
    }
    const uint8_t *buf = (const uint8_t *)g_upload;
    if (size < 4u) {
        return PDFS_E_POLICY_TRUNCATED;
    }
    /* POLICY_BEGIN's crc32 (protocol.md) is the CRC-32 of all uploaded bytes; the blob's
     * own CRC field (its last 4 bytes, what INFO reports) is accepted as well, since
     * host tools quote either. pdfs_policy_load then checks the blob's own CRC. */
    const uint32_t whole_crc = pdfs_crc32(buf, size);
    if (whole_crc != want_crc && rd32(buf + size - 4u) != want_crc) {
        return PDFS_E_POLICY_CRC;
    }
    pdfs_policy_t p;
    int rc = pdfs_policy_load(&p, buf, size);
    if (rc != 0) {
        return rc;
    }
    rc = write_record(buf, size, whole_crc, kick);
    if (rc == 0) {
        rc = load_flash(&p);
        if (rc != 0) {
            rc = PDFS_E_FLASH; /* what was read back is not what was accepted */
        }
    }
    if (rc != 0) {
        /* the old record may be gone: never leave a view into a half-written sector */
        if (s->source == PDFS_POLICY_SRC_FLASH) {
            use_compiled(s);
        }
        return PDFS_E_FLASH;
    }
    s->active = p;
    s->has_active = true;
    s->source = PDFS_POLICY_SRC_FLASH;
    return 0;
}

int pdfs_policy_store_revert(pdfs_policy_store_t *s, void (*kick)(void))
{
    pdfs_policy_store_abort(s);
    if (kick != NULL) {
        kick();
    }
    const int rc = hal_flash_policy_erase();
    use_compiled(s);
    return rc == 0 ? 0 : PDFS_E_FLASH;
}
