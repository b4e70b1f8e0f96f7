/*
 * On-board int8 policy: blob validation and the int8 kernel (pdfs/policy.h).
 * Format and arithmetic: docs/contracts.md section 6 ("pdfs-policy v1"); the Python twins
 * are core/pdfs_core/artifacts/blob.py (same checks, same order, same error codes) and
 * core/pdfs_core/artifacts/int8_reference.py (same arithmetic, bit for bit).
 *
 * Arithmetic (each step float32 or int32, as onnxruntime's QGemm/MLAS computes it):
 *   z  = clamp((x - mean) * inv_std, -clip, clip)
 *   zq = sat8(rhe(z / s_in) + zp_in)                      clamped in float first
 *   acc = b_q[o] + sum_i (xq_i - zp_x) * w_q[o][i]         int32, wrapping
 *   y  = sat8(rhe(float32(acc) * M[o]) + zp_y)
 *   hidden: xq_next = table[y + 128]; last: a = clamp(float32(y - zp_y) * s_y, -1, 1)
 * rhe = round half to even: nearbyintf() in the default rounding mode on the host,
 * VCVTR.S32.F32 (rounds with the FPSCR mode, round-to-nearest-even by default) on the M4F.
 * No float expression here has the form a * b + c, so FMA contraction cannot change a result.
 *
 * Speed (Cortex-M4F, __ARM_FEATURE_DSP): the layer input is widened once per layer to
 * (x - zp_x) int16 pairs in the byte order SXTB16 produces from a word of four int8 weights
 * (bytes 0,2 and 1,3), so each word of weights costs LDR + 2 SXTB16 + 2 SMLAD, four rows per
 * pass sharing the input loads. The plain-C path computes the same sums (integer addition
 * modulo 2^32 is order-independent), so both paths give identical codes.
 */
#include "pdfs/policy.h"

#include <math.h>
#include <string.h>

#include "pdfs/crc.h"
#include "pdfs/sha256.h"

#if defined(__ARM_FEATURE_DSP) && defined(__ARM_FP) && (__ARM_FP & 4)
#include <arm_acle.h>
#define PDFS_POLICY_USE_DSP 1
#else
#define PDFS_POLICY_USE_DSP 0
#endif

/* The compiled-in policy: the generated header defines the blob here (and nowhere else).
 * The export's host check builds this file against a freshly generated header instead. */
#define PDFS_POLICY_DEFAULT_DEFINE_BLOB 1
#ifdef PDFS_POLICY_DEFAULT_HEADER
#include PDFS_POLICY_DEFAULT_HEADER
#else
/* A literal include, so the build's dependency scanner sees the header: a re-export then
 * rebuilds this file (a computed #include is invisible to SCons and left stale objects). */
#include "../generated/policy_default.h"
#endif

_Static_assert(sizeof(float) == 4, "float must be IEEE-754 binary32");
#if defined(__BYTE_ORDER__) && defined(__ORDER_LITTLE_ENDIAN__)
_Static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the blob is little-endian and read in place");
#endif
_Static_assert(PDFS_POLICY_N_LAYERS >= 1u && PDFS_POLICY_N_LAYERS <= PDFS_POLICY_MAX_LAYERS,
               "compiled layer count out of range");
_Static_assert(PDFS_POLICY_MAX_WIDTH % 4u == 0u, "widths are processed in groups of 4");
_Static_assert(PDFS_POLICY_HEADER_SIZE == 64u, "header layout is fixed by contracts.md");
_Static_assert(PDFS_POLICY_MAX_BYTES >= PDFS_POLICY_HEADER_SIZE + 4u, "max blob size too small");

static const uint16_t fw_dims[PDFS_POLICY_N_LAYERS + 1u] = PDFS_POLICY_DIMS;

#define TABLE_SIZE 256u
#define FLAG_PER_CHANNEL 0x1u
#define KNOWN_FLAGS FLAG_PER_CHANNEL
#define SPEC_FIELD 16u

/* ---- little-endian field access -------------------------------------------------------- */

static uint16_t rd16(const uint8_t *b)
{
    return (uint16_t)((uint16_t)b[0] | ((uint16_t)b[1] << 8));
}

static uint32_t rd32(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

static float rdf32(const uint8_t *b)
{
    uint32_t u = rd32(b);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static uint32_t pad4(uint32_t n)
{
    return (n + 3u) & ~3u;
}

/* Finite: exponent not all ones (checked on the bits, independent of compiler float flags). */
static int f32_bits_finite(uint32_t u)
{
    return (u & 0x7F800000u) != 0x7F800000u;
}

static int f32_bits_positive(uint32_t u)
{
    return f32_bits_finite(u) && (u >> 31) == 0u && u != 0u;
}

static int check_floats(const uint8_t *b, uint32_t n, int positive)
{
    for (uint32_t i = 0; i < n; i++) {
        uint32_t u = rd32(b + 4u * i);
        if (positive ? !f32_bits_positive(u) : !f32_bits_finite(u)) {
            return 0;
        }
    }
    return 1;
}

static int zp_ok(int32_t zp)
{
    return zp >= -128 && zp <= 127;
}

static int padding_zero(const uint8_t *b, uint32_t used)
{
    for (uint32_t i = used; i < pad4(used); i++) {
        if (b[i] != 0u) {
            return 0;
        }
    }
    return 1;
}

static uint32_t payload_size(const uint16_t *dims, uint32_t n_layers)
{
    uint32_t size = 4u * dims[0] * 2u + 12u;
    for (uint32_t l = 0; l < n_layers; l++) {
        uint32_t in = dims[l], out = dims[l + 1u];
        size += 8u + 8u * out + pad4(in * out);
        if (l + 1u < n_layers) {
            size += 8u + TABLE_SIZE;
        }
    }
    return size + 8u * dims[n_layers];
}

/* ---- loading ------------------------------------------------------------------------- */

int pdfs_policy_load(pdfs_policy_t *p, const uint8_t *blob, size_t len)
{
    pdfs_policy_t t;

    if (p == NULL || blob == NULL) {
        return PDFS_E_POLICY_TRUNCATED;
    }
    if (((uintptr_t)blob & 3u) != 0u) {
        return PDFS_E_POLICY_VALUE; /* caller bug: the API requires 4-byte alignment */
    }
    if (len > PDFS_POLICY_MAX_BYTES) {
        return PDFS_E_POLICY_TOO_LARGE;
    }
    if (len < 4u) {
        return PDFS_E_POLICY_TRUNCATED;
    }
    if (memcmp(blob, PDFS_POLICY_MAGIC, 4u) != 0) {
        return PDFS_E_POLICY_MAGIC;
    }
    if (len < PDFS_POLICY_HEADER_SIZE) {
        return PDFS_E_POLICY_TRUNCATED;
    }
    if (rd16(blob + 4) != PDFS_POLICY_FORMAT_VERSION || rd16(blob + 6) != PDFS_POLICY_HEADER_SIZE) {
        return PDFS_E_POLICY_VERSION;
    }

    memset(&t, 0, sizeof t);
    t.n_layers = rd16(blob + 32);
    if (t.n_layers < 1u || t.n_layers > PDFS_POLICY_MAX_LAYERS) {
        return PDFS_E_POLICY_SHAPE;
    }
    for (uint32_t i = 0; i < PDFS_POLICY_MAX_LAYERS + 1u; i++) {
        uint16_t d = rd16(blob + 34u + 2u * i);
        if (i <= t.n_layers ? (d < 1u || d > PDFS_POLICY_MAX_WIDTH) : d != 0u) {
            return PDFS_E_POLICY_SHAPE;
        }
        t.dims[i] = d;
    }
    /* the firmware's own shape before the sizes: a blob of another shape is E_SHAPE even when
     * its byte count happens to match (protocol.md, POLICY_COMMIT) */
    if (t.n_layers != PDFS_POLICY_N_LAYERS) {
        return PDFS_E_POLICY_SHAPE;
    }
    for (uint32_t i = 0; i <= PDFS_POLICY_N_LAYERS; i++) {
        if (t.dims[i] != fw_dims[i]) {
            return PDFS_E_POLICY_SHAPE;
        }
    }
    const uint32_t psize = rd32(blob + 48);
    if (psize != payload_size(t.dims, t.n_layers)) {
        return PDFS_E_POLICY_TRUNCATED;
    }
    /* psize <= about 100 KiB for MAX_LAYERS x MAX_WIDTH, so this sum cannot overflow */
    if (len != (size_t)PDFS_POLICY_HEADER_SIZE + psize + 4u) {
        return PDFS_E_POLICY_TRUNCATED;
    }
    const uint32_t crc_stored = rd32(blob + PDFS_POLICY_HEADER_SIZE + psize);
    if (pdfs_crc32(blob, PDFS_POLICY_HEADER_SIZE + psize) != crc_stored) {
        return PDFS_E_POLICY_CRC;
    }
    {
        const size_t n = sizeof PDFS_POLICY_SPEC_ID - 1u;
        if (memcmp(blob + 8, PDFS_POLICY_SPEC_ID, n) != 0) {
            return PDFS_E_POLICY_SPEC;
        }
        for (size_t i = n; i < SPEC_FIELD; i++) {
            if (blob[8u + i] != 0u) {
                return PDFS_E_POLICY_SPEC;
            }
        }
    }
    const uint32_t flags = rd32(blob + 52);
    if ((flags & ~KNOWN_FLAGS) != 0u || rd32(blob + 56) != 0u || rd32(blob + 60) != 0u) {
        return PDFS_E_POLICY_VALUE;
    }

    /* payload: every section starts 4-byte aligned (blob aligned, all sizes multiples of 4) */
    const uint8_t *b = blob + PDFS_POLICY_HEADER_SIZE;
    const uint32_t d0 = t.dims[0];
    if (!check_floats(b, d0, 0) || !check_floats(b + 4u * d0, d0, 1)) {
        return PDFS_E_POLICY_VALUE;
    }
    t.mean = (const float *)(const void *)b;
    t.inv_std = (const float *)(const void *)(b + 4u * d0);
    b += 8u * d0;
    if (!check_floats(b, 2u, 1)) { /* clip, s_in */
        return PDFS_E_POLICY_VALUE;
    }
    t.clip = rdf32(b);
    t.s_in = rdf32(b + 4);
    t.zp_in = (int32_t)rd32(b + 8);
    if (!zp_ok(t.zp_in)) {
        return PDFS_E_POLICY_VALUE;
    }
    b += 12;
    for (uint32_t l = 0; l < t.n_layers; l++) {
        pdfs_policy_layer_t *ly = &t.layers[l];
        ly->in = t.dims[l];
        ly->out = t.dims[l + 1u];
        if (!check_floats(b, 1u, 1)) {
            return PDFS_E_POLICY_VALUE;
        }
        ly->s_y = rdf32(b);
        ly->zp_y = (int32_t)rd32(b + 4);
        if (!zp_ok(ly->zp_y) || !check_floats(b + 8, ly->out, 1)) {
            return PDFS_E_POLICY_VALUE;
        }
        b += 8;
        ly->mult = (const float *)(const void *)b;
        b += 4u * ly->out;
        ly->bias = (const int32_t *)(const void *)b;
        b += 4u * ly->out;
        ly->weight = (const int8_t *)(const void *)b;
        if (!padding_zero(b, (uint32_t)ly->in * ly->out)) {
            return PDFS_E_POLICY_VALUE;
        }
        b += pad4((uint32_t)ly->in * ly->out);
        if (l + 1u < t.n_layers) {
            if (!check_floats(b, 1u, 1)) {
                return PDFS_E_POLICY_VALUE;
            }
            ly->s_t = rdf32(b);
            ly->zp_t = (int32_t)rd32(b + 4);
            if (!zp_ok(ly->zp_t)) {
                return PDFS_E_POLICY_VALUE;
            }
            ly->table = (const int8_t *)(const void *)(b + 8);
            b += 8u + TABLE_SIZE;
        } else {
            ly->s_t = 0.0f;
            ly->zp_t = 0;
            ly->table = NULL;
        }
    }
    const uint32_t dl = t.dims[t.n_layers];
    if (!check_floats(b, 2u * dl, 0)) {
        return PDFS_E_POLICY_VALUE;
    }
    t.act_offset = (const float *)(const void *)b;
    t.act_gain = (const float *)(const void *)(b + 4u * dl);

    {
        /* the header's policy hash names the policy in INFO and every trial log: it must be
         * the hash of what was received (contracts.md 6: first 8 bytes of SHA-256 of the
         * payload), not whatever the header claims */
        uint8_t digest[PDFS_SHA256_BYTES];
        pdfs_sha256(blob + PDFS_POLICY_HEADER_SIZE, psize, digest); /* last: the costliest */
        if (memcmp(digest, blob + 24, 8u) != 0) {
            return PDFS_E_POLICY_HASH;
        }
    }
    memcpy(t.hash, blob + 24, sizeof t.hash);
    t.crc32 = crc_stored;
    t.size = (uint32_t)len;
    *p = t;
    return PDFS_OK;
}

/* ---- arithmetic: shared steps ------------------------------------------------------------ */

#if PDFS_POLICY_USE_DSP
/* Round half to even with the FPSCR rounding mode (default: nearest-even); saturates to
 * int32 (ARMv7-M ARM, A7.7.225 VCVT, VCVTR). */
static inline int32_t rhe_s32(float f)
{
    float r;
    int32_t i;
    __asm__("vcvtr.s32.f32 %0, %1" : "=t"(r) : "t"(f));
    memcpy(&i, &r, sizeof i);
    return i;
}

/* sat8(rhe(f) + zp) for any non-NaN f: VCVTR saturates to int32, QADD adds the zero point
 * saturating, SSAT 8 saturates the sum: equal to clamping in float first, as MLAS does. */
static inline int32_t requant(float f, int32_t zp)
{
    return __ssat(__qadd(rhe_s32(f), zp), 8);
}
#else
static inline int32_t requant(float f, int32_t zp)
{
    const float lo = (float)(-128 - zp);
    const float hi = (float)(127 - zp);
    if (!(f >= lo)) {
        f = lo;
    }
    if (f > hi) {
        f = hi;
    }
    return (int32_t)nearbyintf(f) + zp;
}
#endif

/* Input quantization: z / s_in clamped in float first, NaN to the lowest code (as the
 * reference). */
static inline int32_t quantize_input(float obs, float mean, float inv_std, float clip, float s_in, int32_t zp)
{
    float z = (obs - mean) * inv_std;
    if (z > clip) {
        z = clip;
    }
    if (z < -clip) {
        z = -clip;
    }
    float q = z / s_in;
    const float lo = (float)(-128 - zp);
    const float hi = (float)(127 - zp);
    if (!(q >= lo)) {
        q = lo;
    }
    if (q > hi) {
        q = hi;
    }
    return requant(q, zp);
}

static inline int32_t wrap_s32(uint32_t u)
{
    int32_t s;
    memcpy(&s, &u, sizeof s);
    return s;
}

static float dequant_action(int32_t y, const pdfs_policy_layer_t *ll)
{
    float a = (float)(y - ll->zp_y) * ll->s_y;
    if (a > 1.0f) {
        a = 1.0f;
    }
    if (a < -1.0f) {
        a = -1.0f;
    }
    return a;
}

/* ---- plain C: any shape, every target (the host build runs this) ---------------------- */

static void linear_plain(const pdfs_policy_layer_t *ly, const int8_t *x, int32_t zp_x, int8_t *y)
{
    int16_t xs[PDFS_POLICY_MAX_WIDTH];
    const uint32_t in = ly->in;
    for (uint32_t i = 0; i < in; i++) {
        xs[i] = (int16_t)((int32_t)x[i] - zp_x);
    }
    for (uint32_t o = 0; o < ly->out; o++) {
        const int8_t *w = ly->weight + o * in;
        uint32_t acc = (uint32_t)ly->bias[o]; /* int32 arithmetic modulo 2^32, as MLAS */
        for (uint32_t i = 0; i < in; i++) {
            acc += (uint32_t)((int32_t)xs[i] * (int32_t)w[i]);
        }
        y[o] = (int8_t)requant((float)wrap_s32(acc) * ly->mult[o], ly->zp_y);
    }
}

static void infer_plain(const pdfs_policy_t *p, const float *obs, float *action, int8_t *codes_out)
{
    /* two ping-pong code buffers */
    int8_t buf[2][PDFS_POLICY_MAX_WIDTH];
    int8_t *x = buf[0];
    int8_t *y = buf[1];
    for (uint32_t i = 0; i < p->dims[0]; i++) {
        x[i] = (int8_t)quantize_input(obs[i], p->mean[i], p->inv_std[i], p->clip, p->s_in, p->zp_in);
    }
    int32_t zp_x = p->zp_in;
    const uint32_t last = p->n_layers - 1u;
    for (uint32_t l = 0; l <= last; l++) {
        const pdfs_policy_layer_t *ly = &p->layers[l];
        linear_plain(ly, x, zp_x, y);
        if (codes_out != NULL) {
            memcpy(codes_out, y, ly->out);
            codes_out += ly->out;
        }
        if (l < last) {
            for (uint32_t o = 0; o < ly->out; o++) {
                x[o] = ly->table[(int32_t)y[o] + 128];
            }
            zp_x = ly->zp_t;
        }
    }
    for (uint32_t o = 0; o < p->layers[last].out; o++) {
        action[o] = dequant_action(y[o], &p->layers[last]);
    }
}

/* ---- Cortex-M4F: the compiled shape, DSP instructions ---------------------------------- */
#if PDFS_POLICY_USE_DSP
/*
 * Layer inputs live as xp[]: (x - zp_x) as int16 pairs in the order SXTB16 extracts a word
 * of four int8 weights: for input group g (inputs 4g..4g+3), xp[2g] = (x[4g] | x[4g+2] << 16)
 * and xp[2g+1] = (x[4g+1] | x[4g+3] << 16). One weight word w then costs
 *   SMLAD(SXTB16(w), xp[2g], acc); SMLAD(SXTB16(w ROR 8), xp[2g+1], acc)
 * = w0 x0 + w2 x2 + w1 x1 + w3 x3. Rows are processed four at a time, sharing the xp loads;
 * the dims are compile-time constants (the loaded policy's dims equal PDFS_POLICY_DIMS,
 * checked by pdfs_policy_load), so the group loops unroll into immediate-offset loads.
 * A hidden layer's four outputs of one pass are exactly one input group of the next layer:
 * they are requantized, looked up in the tanh table and packed into the next xp at once.
 */
#define PDFS_INLINE static inline __attribute__((always_inline))

PDFS_INLINE uint32_t ld32(const void *ptr)
{
    uint32_t v;
    memcpy(&v, ptr, sizeof v);
    return v;
}

PDFS_INLINE int32_t sxtb16_ror8(int32_t x)
{
    int32_t r;
    __asm__("sxtb16 %0, %1, ror #8" : "=r"(r) : "r"(x));
    return r;
}

PDFS_INLINE int32_t pack16(int32_t lo, int32_t hi)
{
    return (int32_t)(((uint32_t)lo & 0xFFFFu) | ((uint32_t)hi << 16));
}

/* acc[r] = bias[r] + row r of w (rows of `in` int8) . x, for r < rows (1..4) */
PDFS_INLINE void dot_rows(const int8_t *w, const int32_t *bias, const int32_t *xp, uint32_t in, uint32_t rows,
                          int32_t *acc)
{
    int32_t a0 = bias[0];
    int32_t a1 = rows > 1u ? bias[1] : 0;
    int32_t a2 = rows > 2u ? bias[2] : 0;
    int32_t a3 = rows > 3u ? bias[3] : 0;
#pragma GCC unroll 32
    for (uint32_t g = 0; g < in / 4u; g++) {
        const int32_t x02 = xp[2u * g];
        const int32_t x13 = xp[2u * g + 1u];
        int32_t v = (int32_t)ld32(w + 4u * g);
        a0 = __smlad(__sxtb16(v), x02, a0);
        a0 = __smlad(sxtb16_ror8(v), x13, a0);
        if (rows > 1u) {
            v = (int32_t)ld32(w + in + 4u * g);
            a1 = __smlad(__sxtb16(v), x02, a1);
            a1 = __smlad(sxtb16_ror8(v), x13, a1);
        }
        if (rows > 2u) {
            v = (int32_t)ld32(w + 2u * in + 4u * g);
            a2 = __smlad(__sxtb16(v), x02, a2);
            a2 = __smlad(sxtb16_ror8(v), x13, a2);
        }
        if (rows > 3u) {
            v = (int32_t)ld32(w + 3u * in + 4u * g);
            a3 = __smlad(__sxtb16(v), x02, a3);
            a3 = __smlad(sxtb16_ror8(v), x13, a3);
        }
    }
    acc[0] = a0;
    acc[1] = a1;
    acc[2] = a2;
    acc[3] = a3;
}

/* One layer of in -> out (compile-time constants). Writes the output codes y[out]; for a
 * hidden layer (table != NULL) also the next layer's packed input xn[out / 2]. */
PDFS_INLINE void layer_dsp(const pdfs_policy_layer_t *ly, uint32_t in, uint32_t out, const int32_t *xp, int8_t *y,
                           int32_t *xn)
{
    const int8_t *w = ly->weight;
    const float *mult = ly->mult;
    const int32_t zp_y = ly->zp_y;
    int32_t acc[4];
    uint32_t o = 0;
    if (xn != NULL) {
        const int8_t *tab = ly->table + 128;
        const int32_t zz = pack16(ly->zp_t, ly->zp_t);
        for (; o + 4u <= out; o += 4u) {
            dot_rows(w + o * in, ly->bias + o, xp, in, 4u, acc);
            const int32_t y0 = requant((float)acc[0] * mult[o], zp_y);
            const int32_t y1 = requant((float)acc[1] * mult[o + 1u], zp_y);
            const int32_t y2 = requant((float)acc[2] * mult[o + 2u], zp_y);
            const int32_t y3 = requant((float)acc[3] * mult[o + 3u], zp_y);
            y[o] = (int8_t)y0;
            y[o + 1u] = (int8_t)y1;
            y[o + 2u] = (int8_t)y2;
            y[o + 3u] = (int8_t)y3;
            xn[o / 2u] = __ssub16(pack16(tab[y0], tab[y2]), zz);
            xn[o / 2u + 1u] = __ssub16(pack16(tab[y1], tab[y3]), zz);
        }
        return; /* hidden widths are multiples of 4 on this path (see infer_dsp) */
    }
    for (; o + 4u <= out; o += 4u) {
        dot_rows(w + o * in, ly->bias + o, xp, in, 4u, acc);
        for (uint32_t r = 0; r < 4u; r++) {
            y[o + r] = (int8_t)requant((float)acc[r] * mult[o + r], zp_y);
        }
    }
    if (o < out) {
        dot_rows(w + o * in, ly->bias + o, xp, in, out - o, acc);
        for (uint32_t r = 0; r < out - o; r++) {
            y[o + r] = (int8_t)requant((float)acc[r] * mult[o + r], zp_y);
        }
    }
}

/* Whether the compiled shape suits this path (folded at compile time). */
static int dsp_shape_ok(void)
{
    for (uint32_t l = 0; l < PDFS_POLICY_N_LAYERS; l++) {
        if ((fw_dims[l] & 3u) != 0u) { /* every layer input, i.e. dims0 and each hidden width */
            return 0;
        }
    }
    return 1;
}

static void infer_dsp(const pdfs_policy_t *p, const float *obs, float *action, int8_t *codes_out)
{
    int32_t xp[2][PDFS_POLICY_MAX_WIDTH / 2u];
    int8_t y[PDFS_POLICY_MAX_WIDTH];
    {
        const int32_t zp = p->zp_in;
        const int32_t zz = pack16(zp, zp);
#pragma GCC unroll 32
        for (uint32_t g = 0; g < fw_dims[0] / 4u; g++) {
            int32_t q[4];
            for (uint32_t k = 0; k < 4u; k++) {
                const uint32_t i = 4u * g + k;
                q[k] = quantize_input(obs[i], p->mean[i], p->inv_std[i], p->clip, p->s_in, zp);
            }
            xp[0][2u * g] = __ssub16(pack16(q[0], q[2]), zz);
            xp[0][2u * g + 1u] = __ssub16(pack16(q[1], q[3]), zz);
        }
    }
#pragma GCC unroll 8
    for (uint32_t l = 0; l < PDFS_POLICY_N_LAYERS; l++) {
        const pdfs_policy_layer_t *ly = &p->layers[l];
        const int hidden = l + 1u < PDFS_POLICY_N_LAYERS;
        layer_dsp(ly, fw_dims[l], fw_dims[l + 1u], xp[l & 1u], y, hidden ? xp[(l + 1u) & 1u] : NULL);
        if (codes_out != NULL) {
            memcpy(codes_out, y, fw_dims[l + 1u]);
            codes_out += fw_dims[l + 1u];
        }
    }
    const pdfs_policy_layer_t *ll = &p->layers[PDFS_POLICY_N_LAYERS - 1u];
    for (uint32_t o = 0; o < fw_dims[PDFS_POLICY_N_LAYERS]; o++) {
        action[o] = dequant_action(y[o], ll);
    }
}
#endif /* PDFS_POLICY_USE_DSP */

int pdfs_policy_infer(const pdfs_policy_t *p, const float *obs, float *action, int8_t *codes_out)
{
    if (p == NULL || obs == NULL || action == NULL || p->n_layers < 1u || p->n_layers > PDFS_POLICY_MAX_LAYERS) {
        return PDFS_E_POLICY_VALUE;
    }
#if PDFS_POLICY_USE_DSP
    /* a loaded policy always has the compiled shape (pdfs_policy_load checks it) */
    if (dsp_shape_ok() && p->n_layers == PDFS_POLICY_N_LAYERS) {
        infer_dsp(p, obs, action, codes_out);
        return PDFS_OK;
    }
#endif
    infer_plain(p, obs, action, codes_out);
    return PDFS_OK;
}
