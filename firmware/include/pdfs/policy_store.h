/*
 * Which policy is active, and how a new one arrives: upload (POLICY_BEGIN / CHUNK / COMMIT)
 * into a static RAM buffer, validation by pdfs_policy_load(), persistence in the flash
 * policy sector through the HAL, and the compiled-in fallback (docs/contracts.md 6,
 * docs/protocol.md). No heap: the active pdfs_policy_t views either the compiled-in array
 * or the flash sector.
 *
 * Flash record at the start of the sector (all u32, little-endian):
 *   magic "PDFR" | blob length | CRC-32 of all blob bytes | ~blob length | blob bytes
 * The blob is programmed first and the header last, so an interrupted write leaves no
 * valid record (the sector then reads as absent and the compiled-in policy is used).
 */
#ifndef PDFS_POLICY_STORE_H
#define PDFS_POLICY_STORE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pdfs/err.h"
#include "pdfs/policy.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_POLICY_RECORD_MAGIC 0x52464450u /* "PDFR" little-endian */
#define PDFS_POLICY_RECORD_HEADER 16u

enum { PDFS_POLICY_SRC_NONE = 0xFF, PDFS_POLICY_SRC_COMPILED = 0, PDFS_POLICY_SRC_FLASH = 1 };

typedef struct {
    pdfs_policy_t active;
    bool has_active;
    uint8_t source;        /* PDFS_POLICY_SRC_* */
    int flash_status;      /* why the flash record was not used at boot (0 = used/absent) */
    /* upload */
    bool open;
    uint32_t size, crc32, next;
} pdfs_policy_store_t;

/* Boot: the flash record if present and valid, else the compiled-in blob. */
void pdfs_policy_store_init(pdfs_policy_store_t *s);

/* POLICY_BEGIN's size: PDFS_E_POLICY_TOO_LARGE above PDFS_POLICY_MAX_BYTES,
 * PDFS_E_POLICY_TRUNCATED below a header and a CRC (68 bytes), else 0. */
PDFS_MUST_CHECK int pdfs_policy_store_check_size(uint32_t size);
PDFS_MUST_CHECK int pdfs_policy_store_begin(pdfs_policy_store_t *s, uint32_t size, uint32_t crc32);
PDFS_MUST_CHECK int pdfs_policy_store_chunk(pdfs_policy_store_t *s, uint32_t offset,
                                            const uint8_t *data, size_t n);
/* Validate the uploaded blob (size complete; POLICY_BEGIN's crc32 equal to the CRC-32 of
 * all uploaded bytes or to the blob's own CRC field; then pdfs_policy_load), store it in
 * flash, verify, activate it. On any error the upload is
 * closed and the active policy is unchanged (unless the flash write itself failed after
 * the old record was erased: then the compiled-in policy becomes active). */
PDFS_MUST_CHECK int pdfs_policy_store_commit(pdfs_policy_store_t *s, void (*kick)(void));
/* Erase the stored record and activate the compiled-in policy. */
PDFS_MUST_CHECK int pdfs_policy_store_revert(pdfs_policy_store_t *s, void (*kick)(void));
/* Drop an open upload. */
void pdfs_policy_store_abort(pdfs_policy_store_t *s);

/* The upload buffer (for the tests' white-box checks; the store owns it). */
const uint8_t *pdfs_policy_store_buffer(void);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_POLICY_STORE_H */
