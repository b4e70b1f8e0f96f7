/*
 * Consistent Overhead Byte Stuffing (Cheshire & Baker 1999), as host/pdfs_host/protocol/
 * cobs.py encodes it: a run of 254 non-zero bytes is closed by a 0xFF code (no implied
 * zero) and the output always ends with a final block, possibly empty (code 0x01). The
 * decoder accepts that and the variant without the empty final block.
 * Encoded size is at most n + n/254 + 1 bytes.
 */
#ifndef PDFS_COBS_H
#define PDFS_COBS_H

#include <stddef.h>
#include <stdint.h>

#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_COBS_MAX_ENCODED(n) ((n) + (n) / 254u + 1u)

/* Encode in[0..n) into out (cap bytes). Returns the encoded length, or 0 if cap is too
 * small (nothing useful in out then). Never writes a zero byte. */
size_t pdfs_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* Decode in[0..n) (no delimiter) into out (cap bytes). Returns the decoded length, or
 * PDFS_E_FRAMING (a zero byte inside, a code running past the end, or out too small). */
PDFS_MUST_CHECK int pdfs_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_COBS_H */
