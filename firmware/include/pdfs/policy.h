/*
 * On-board int8 policy: loading (from the compiled-in header or an uploaded blob) and
 * inference. Format and arithmetic: docs/contracts.md, section 6 ("pdfs-policy v1").
 * Portable C11, no heap: a pdfs_policy_t is a view (pointers) into blob bytes that the caller
 * keeps alive (flash, or the const array of the generated header).
 */
#ifndef PDFS_POLICY_H
#define PDFS_POLICY_H

#include <stddef.h>
#include <stdint.h>

#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_POLICY_MAGIC "PDFP"
#define PDFS_POLICY_FORMAT_VERSION 1u
#define PDFS_POLICY_HEADER_SIZE 64u
#define PDFS_POLICY_SPEC_ID "obs_v1"
#ifndef PDFS_POLICY_MAX_BYTES
#define PDFS_POLICY_MAX_BYTES 16384u
#endif
#define PDFS_POLICY_MAX_LAYERS 6u
#define PDFS_POLICY_MAX_WIDTH 128u

/* The shape this firmware is built for (contracts.md: dims = [12, 64, 64, 3]). */
#define PDFS_OBS_DIM 12u
#define PDFS_ACT_DIM 3u
#define PDFS_POLICY_N_LAYERS 3u
#define PDFS_POLICY_DIMS {12u, 64u, 64u, 3u}

/* Errors: pdfs_err_t (pdfs/err.h), the PDFS_E_POLICY_* codes, which equal the protocol's NACK
 * codes negated (docs/protocol.md); success is PDFS_OK. */

typedef struct {
    float s_y;             /* output scale of the Linear */
    int32_t zp_y;          /* output zero point */
    const float *mult;     /* [out] requantization multipliers (float32, as onnxruntime) */
    const int32_t *bias;   /* [out] int32 bias, scale s_x * s_w[o] */
    const int8_t *weight;  /* [out][in] row-major */
    float s_t;             /* hidden layers: scale of the activation output (next input) */
    int32_t zp_t;          /* hidden layers: its zero point */
    const int8_t *table;   /* hidden layers: [256] tanh table indexed by y + 128; NULL last */
    uint16_t in, out;
} pdfs_policy_layer_t;

typedef struct {
    uint16_t n_layers;
    uint16_t dims[PDFS_POLICY_MAX_LAYERS + 1];
    const float *mean;     /* [dims[0]] */
    const float *inv_std;  /* [dims[0]] */
    float clip;
    float s_in;
    int32_t zp_in;
    pdfs_policy_layer_t layers[PDFS_POLICY_MAX_LAYERS];
    const float *act_offset; /* [dims[L]] */
    const float *act_gain;   /* [dims[L]] */
    uint8_t hash[8];
    uint32_t crc32;          /* CRC-32 of the whole blob as stored */
    uint32_t size;           /* total blob size in bytes, CRC included */
} pdfs_policy_t;

/* Validates blob[0..len) completely (magic, version, spec id, shape against this firmware,
 * payload size, CRC-32, finite values, scales > 0) and fills *p with views into blob.
 * blob must be 4-byte aligned. On error *p is left untouched. */
__attribute__((warn_unused_result))
int pdfs_policy_load(pdfs_policy_t *p, const uint8_t *blob, size_t len);

/* Raw obs_v1 features -> action in [-1, 1]^3 (contracts.md 6: normalise, quantize, int8
 * layers, dequantize, clip). Optional: codes_out (if not NULL) receives the int8 codes of
 * every layer output (for the test vectors): layer l's codes at codes_out + sum of previous
 * outs. Returns PDFS_OK. Never allocates. */
int pdfs_policy_infer(const pdfs_policy_t *p, const float *obs, float *action,
                      int8_t *codes_out);

/* The compiled-in policy (firmware/src/generated/policy_default.h). */
extern const uint8_t pdfs_policy_default_blob[];
extern const uint32_t pdfs_policy_default_blob_len;

#ifdef __cplusplus
}
#endif
#endif /* PDFS_POLICY_H */
