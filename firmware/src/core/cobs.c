/* COBS encode / decode; see pdfs/cobs.h for the exact variant. */
#include "pdfs/cobs.h"

size_t pdfs_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t code_at = 0; /* where the current block's code byte goes */
    size_t o = 1;       /* next write position in out */
    uint8_t code = 1;   /* 1 + number of data bytes in the current block */

    if (cap == 0u) {
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        if (in[i] != 0u) {
            if (o >= cap) {
                return 0;
            }
            out[o++] = in[i];
            code++;
        }
        if (in[i] == 0u || code == 0xFFu) {
            /* a zero ends the block (implied zero); 254 data bytes end it with code 0xFF
             * (no implied zero) */
            out[code_at] = code;
            if (o >= cap) {
                return 0;
            }
            code_at = o++;
            code = 1;
        }
    }
    out[code_at] = code; /* the final block, possibly empty (code 1) */
    return o;
}

int pdfs_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t i = 0;
    size_t o = 0;
    while (i < n) {
        const uint8_t code = in[i++];
        if (code == 0u) {
            return PDFS_E_FRAMING;
        }
        const size_t len = (size_t)code - 1u;
        if (len > n - i) {
            return PDFS_E_FRAMING; /* code runs past the end */
        }
        if (len > cap - o) {
            return PDFS_E_FRAMING;
        }
        for (size_t k = 0; k < len; k++) {
            const uint8_t b = in[i++];
            if (b == 0u) {
                return PDFS_E_FRAMING;
            }
            out[o++] = b;
        }
        if (i < n && code != 0xFFu) {
            if (o >= cap) {
                return PDFS_E_FRAMING;
            }
            out[o++] = 0u;
        }
    }
    return (int)o;
}
