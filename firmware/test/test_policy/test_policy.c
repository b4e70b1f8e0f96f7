/*
 * The int8 policy (pdfs/policy.h, firmware/src/core/policy.c):
 *  - the kernel reproduces the Python int8 reference on the generated test vectors
 *    (firmware/test/vectors/policy_vectors.h, written by `pdfs export`) with 0 mismatches:
 *    every layer's codes and every action bit;
 *  - the compiled-in policy (firmware/src/generated/policy_default.h) is the one the vectors
 *    were made from (else the generated files are stale: re-run the export);
 *  - pdfs_policy_load refuses every corrupted or mismatched blob with its specific code
 *    (bad CRC, magic, version, spec id, shape, truncation, size, NaN/inf/out-of-range
 *    numbers) and leaves the caller's policy untouched.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "pdfs/crc.h"
#include "pdfs/policy.h"

#include "../vectors/policy_vectors.h"

/* a writable, aligned copy of the vectors' blob, with room to grow */
static uint32_t work_words[(PDFS_POLICY_MAX_BYTES + 64u) / 4u];
#define WORK ((uint8_t *)work_words)

static void wr16(uint8_t *b, uint16_t v)
{
    b[0] = (uint8_t)v;
    b[1] = (uint8_t)(v >> 8);
}

static void wr32(uint8_t *b, uint32_t v)
{
    for (int i = 0; i < 4; i++) {
        b[i] = (uint8_t)(v >> (8 * i));
    }
}

static uint32_t rd32(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

static size_t fresh_copy(void)
{
    memset(work_words, 0, sizeof work_words);
    memcpy(WORK, pdfs_vectors_blob, PDFS_VECTORS_BLOB_SIZE);
    return PDFS_VECTORS_BLOB_SIZE;
}

/* Recomputes the CRC of a blob of len bytes (header says P = len - 68). */
static void reseal(size_t len)
{
    wr32(WORK + len - 4u, pdfs_crc32(WORK, len - 4u));
}

static int load_work(size_t len)
{
    pdfs_policy_t p;
    return pdfs_policy_load(&p, WORK, len);
}

/* ---- the kernel against the reference --------------------------------------------------- */

static unsigned run_vectors(const pdfs_policy_t *p, unsigned *first_bad)
{
    unsigned bad = 0;
    *first_bad = PDFS_VECTORS_COUNT;
    for (unsigned v = 0; v < PDFS_VECTORS_COUNT; v++) {
        float action[PDFS_VECTORS_ACT_DIM];
        int8_t codes[PDFS_VECTORS_N_CODES];
        assert_int_equal(pdfs_policy_infer(p, pdfs_vectors_obs[v], action, codes), PDFS_OK);
        if (memcmp(codes, pdfs_vectors_codes[v], sizeof codes) != 0 ||
            memcmp(action, pdfs_vectors_action[v], sizeof action) != 0) {
            if (bad == 0) {
                *first_bad = v;
            }
            bad++;
        }
    }
    return bad;
}

static void test_vectors_blob_loads(void **state)
{
    (void)state;
    static const uint16_t dims[] = PDFS_POLICY_DIMS;
    pdfs_policy_t p;
    assert_int_equal(pdfs_policy_load(&p, pdfs_vectors_blob, PDFS_VECTORS_BLOB_SIZE), PDFS_OK);
    assert_int_equal(p.n_layers, PDFS_POLICY_N_LAYERS);
    for (unsigned i = 0; i <= PDFS_POLICY_N_LAYERS; i++) {
        assert_int_equal(p.dims[i], dims[i]);
    }
    assert_memory_equal(p.hash, pdfs_vectors_policy_hash, 8);
    assert_int_equal(p.crc32, PDFS_VECTORS_POLICY_CRC32);
    assert_int_equal(p.size, PDFS_VECTORS_BLOB_SIZE);
    assert_null(p.layers[PDFS_POLICY_N_LAYERS - 1u].table);
    assert_non_null(p.layers[0].table);
}

static void test_kernel_equals_reference_on_vectors(void **state)
{
    (void)state;
    pdfs_policy_t p;
    unsigned first_bad;
    assert_int_equal(pdfs_policy_load(&p, pdfs_vectors_blob, PDFS_VECTORS_BLOB_SIZE), PDFS_OK);
    unsigned bad = run_vectors(&p, &first_bad);
    printf("# kernel vs reference: %u vectors, %u mismatches\n", (unsigned)PDFS_VECTORS_COUNT, bad);
    if (bad != 0u) {
        fail_msg("%u of %u vectors differ from the Python int8 reference (first: vector %u)", bad,
                 (unsigned)PDFS_VECTORS_COUNT, first_bad);
    }
}

static void test_codes_out_is_optional(void **state)
{
    (void)state;
    pdfs_policy_t p;
    assert_int_equal(pdfs_policy_load(&p, pdfs_vectors_blob, PDFS_VECTORS_BLOB_SIZE), PDFS_OK);
    for (unsigned v = 0; v < PDFS_VECTORS_COUNT; v += 7u) {
        float action[PDFS_VECTORS_ACT_DIM];
        assert_int_equal(pdfs_policy_infer(&p, pdfs_vectors_obs[v], action, NULL), PDFS_OK);
        assert_memory_equal(action, pdfs_vectors_action[v], sizeof action);
        for (unsigned a = 0; a < PDFS_VECTORS_ACT_DIM; a++) {
            assert_true(action[a] >= -1.0f && action[a] <= 1.0f);
        }
    }
}

static void test_default_policy_is_the_vectors_policy(void **state)
{
    (void)state;
    pdfs_policy_t p;
    unsigned first_bad;
    assert_int_equal(pdfs_policy_load(&p, pdfs_policy_default_blob, pdfs_policy_default_blob_len), PDFS_OK);
    if (p.crc32 != PDFS_VECTORS_POLICY_CRC32 || memcmp(p.hash, pdfs_vectors_policy_hash, 8) != 0) {
        fail_msg("the compiled-in policy (crc 0x%08X) is not the one the vectors were made from (crc 0x%08X): "
                 "re-run `pdfs export` with --header and --vectors-header",
                 (unsigned)p.crc32, (unsigned)PDFS_VECTORS_POLICY_CRC32);
    }
    assert_int_equal(run_vectors(&p, &first_bad), 0u);
}

static void test_infer_rejects_bad_arguments(void **state)
{
    (void)state;
    pdfs_policy_t p;
    float action[PDFS_VECTORS_ACT_DIM];
    assert_int_equal(pdfs_policy_load(&p, pdfs_vectors_blob, PDFS_VECTORS_BLOB_SIZE), PDFS_OK);
    assert_int_equal(pdfs_policy_infer(NULL, pdfs_vectors_obs[0], action, NULL), PDFS_E_POLICY_VALUE);
    assert_int_equal(pdfs_policy_infer(&p, NULL, action, NULL), PDFS_E_POLICY_VALUE);
    assert_int_equal(pdfs_policy_infer(&p, pdfs_vectors_obs[0], NULL, NULL), PDFS_E_POLICY_VALUE);
    pdfs_policy_t empty;
    memset(&empty, 0, sizeof empty);
    assert_int_equal(pdfs_policy_infer(&empty, pdfs_vectors_obs[0], action, NULL), PDFS_E_POLICY_VALUE);
}

/* ---- corrupted and mismatched blobs ---------------------------------------------------- */

static void test_bad_crc_refused(void **state)
{
    (void)state;
    size_t len = fresh_copy();
    WORK[64 + 200] ^= 0x01u; /* one payload bit */
    assert_int_equal(load_work(len), PDFS_E_POLICY_CRC);
    len = fresh_copy();
    WORK[len - 1u] ^= 0x80u; /* the stored CRC itself */
    assert_int_equal(load_work(len), PDFS_E_POLICY_CRC);
    len = fresh_copy();
    WORK[24] ^= 0xFFu; /* the policy hash is covered by the CRC too */
    assert_int_equal(load_work(len), PDFS_E_POLICY_CRC);
}

static void test_bad_magic_refused(void **state)
{
    (void)state;
    size_t len = fresh_copy();
    WORK[0] = 'X';
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_MAGIC);
    assert_int_equal(load_work(3), PDFS_E_POLICY_TRUNCATED); /* too short to hold a magic */
}

static void test_bad_version_refused(void **state)
{
    (void)state;
    size_t len = fresh_copy();
    wr16(WORK + 4, 2);
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VERSION);
    len = fresh_copy();
    wr16(WORK + 6, 60); /* header size */
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VERSION);
}

static void test_wrong_spec_refused(void **state)
{
    (void)state;
    size_t len = fresh_copy();
    memcpy(WORK + 8, "obs_v2", 6);
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SPEC);
    len = fresh_copy();
    WORK[8 + 7] = 'x'; /* "obs_v1\0x": not NUL-padded */
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SPEC);
}

/* payload size of a shape, as contracts.md 6 lays it out (independent of policy.c) */
static uint32_t payload_of(const uint16_t *dims, unsigned n_layers)
{
    uint32_t size = 8u * dims[0] + 12u;
    for (unsigned l = 0; l < n_layers; l++) {
        size += 8u + 8u * dims[l + 1u] + (((uint32_t)dims[l] * dims[l + 1u] + 3u) & ~3u);
        if (l + 1u < n_layers) {
            size += 8u + 256u;
        }
    }
    return size + 8u * dims[n_layers];
}

static void test_wrong_shape_refused(void **state)
{
    (void)state;
    /* a self-consistent blob of another shape (12-32-32-3): right size, right CRC */
    static const uint16_t other[] = {12u, 32u, 32u, 3u};
    memset(work_words, 0, sizeof work_words);
    memcpy(WORK, pdfs_vectors_blob, 64);
    for (unsigned i = 0; i < 4; i++) {
        wr16(WORK + 34u + 2u * i, other[i]);
    }
    uint32_t p = payload_of(other, 3);
    wr32(WORK + 48, p);
    size_t len = 64u + p + 4u;
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SHAPE);

    /* one layer more than the firmware: 12-64-64-64-3 */
    static const uint16_t deeper[] = {12u, 64u, 64u, 64u, 3u};
    memset(work_words, 0, sizeof work_words);
    memcpy(WORK, pdfs_vectors_blob, 64);
    wr16(WORK + 32, 4);
    for (unsigned i = 0; i < 5; i++) {
        wr16(WORK + 34u + 2u * i, deeper[i]);
    }
    p = payload_of(deeper, 4);
    wr32(WORK + 48, p);
    len = 64u + p + 4u;
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SHAPE);

    /* malformed shapes: no layers, too many, a zero width, a width above the maximum, a
     * non-zero dim after the last layer */
    len = fresh_copy();
    wr16(WORK + 32, 0);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SHAPE);
    len = fresh_copy();
    wr16(WORK + 32, PDFS_POLICY_MAX_LAYERS + 1u);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SHAPE);
    len = fresh_copy();
    wr16(WORK + 36, 0);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SHAPE);
    len = fresh_copy();
    wr16(WORK + 36, PDFS_POLICY_MAX_WIDTH + 1u);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SHAPE);
    len = fresh_copy();
    wr16(WORK + 34 + 2 * 4, 7);
    assert_int_equal(load_work(len), PDFS_E_POLICY_SHAPE);
}

static void test_truncated_refused(void **state)
{
    (void)state;
    size_t len = fresh_copy();
    assert_int_equal(load_work(len - 1u), PDFS_E_POLICY_TRUNCATED);
    assert_int_equal(load_work(len - 100u), PDFS_E_POLICY_TRUNCATED);
    assert_int_equal(load_work(63), PDFS_E_POLICY_TRUNCATED);
    assert_int_equal(load_work(0), PDFS_E_POLICY_TRUNCATED);
    assert_int_equal(load_work(len + 4u), PDFS_E_POLICY_TRUNCATED); /* trailing bytes */
    wr32(WORK + 48, rd32(WORK + 48) - 4u);                         /* payload size field */
    assert_int_equal(load_work(len), PDFS_E_POLICY_TRUNCATED);
    pdfs_policy_t p;
    assert_int_equal(pdfs_policy_load(&p, NULL, len), PDFS_E_POLICY_TRUNCATED);
}

static void test_too_large_refused(void **state)
{
    (void)state;
    (void)fresh_copy();
    assert_int_equal(load_work(PDFS_POLICY_MAX_BYTES + 1u), PDFS_E_POLICY_TOO_LARGE);
}

/* Writes a float into the blob at the position a loaded policy's pointer shows. */
static void poke_float(const void *where, float value)
{
    memcpy((void *)(uintptr_t)where, &value, sizeof value);
}

static void test_bad_values_refused(void **state)
{
    (void)state;
    pdfs_policy_t p;
    size_t len;
    const float nan = __builtin_nanf("");
    const float inf = __builtin_inff();

    /* NaN weights: the requantization multiplier of layer 1, output 5 */
    len = fresh_copy();
    assert_int_equal(pdfs_policy_load(&p, WORK, len), PDFS_OK);
    poke_float(&p.layers[1].mult[5], nan);
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);

    const struct {
        size_t offset_from_payload; /* bytes after the header */
        float value;
    } floats[] = {
        {0, inf},                             /* mean[0] */
        {4u * PDFS_OBS_DIM + 8u, 0.0f},       /* inv_std[2] = 0 */
        {4u * PDFS_OBS_DIM * 2u, -10.0f},     /* clip < 0 */
        {4u * PDFS_OBS_DIM * 2u + 4u, -0.5f}, /* s_in < 0 */
        {4u * PDFS_OBS_DIM * 2u + 4u, nan},   /* s_in NaN */
    };
    for (size_t i = 0; i < sizeof floats / sizeof floats[0]; i++) {
        len = fresh_copy();
        memcpy(WORK + 64u + floats[i].offset_from_payload, &floats[i].value, sizeof(float));
        reseal(len);
        assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);
    }

    /* the output scale of layer 0 and the tanh output scale */
    len = fresh_copy();
    assert_int_equal(pdfs_policy_load(&p, WORK, len), PDFS_OK);
    poke_float((const uint8_t *)p.layers[0].mult - 8, 0.0f); /* s_y sits 8 bytes before M */
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);
    len = fresh_copy();
    assert_int_equal(pdfs_policy_load(&p, WORK, len), PDFS_OK);
    poke_float(p.layers[0].table - 8, inf); /* s_t sits 8 bytes before the table */
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);

    /* zero points out of int8 range: zp_in, and layer 2's zp_y */
    len = fresh_copy();
    wr32(WORK + 64u + 8u * PDFS_OBS_DIM + 8u, 200u);
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);
    len = fresh_copy();
    assert_int_equal(pdfs_policy_load(&p, WORK, len), PDFS_OK);
    wr32((uint8_t *)(uintptr_t)p.layers[2].mult - 4, (uint32_t)-129);
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);

    /* act_gain NaN (the last float before the CRC) */
    len = fresh_copy();
    poke_float(WORK + len - 8u, nan);
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);

    /* unknown flag bit, reserved words */
    len = fresh_copy();
    wr32(WORK + 52, 0x2u);
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);
    len = fresh_copy();
    wr32(WORK + 60, 1u);
    reseal(len);
    assert_int_equal(load_work(len), PDFS_E_POLICY_VALUE);
}

static void test_misaligned_blob_refused(void **state)
{
    (void)state;
    size_t len = fresh_copy();
    memmove(WORK + 1, WORK, len);
    pdfs_policy_t p;
    assert_int_equal(pdfs_policy_load(&p, WORK + 1, len), PDFS_E_POLICY_VALUE);
}

static void test_refused_load_leaves_policy_untouched(void **state)
{
    (void)state;
    pdfs_policy_t p, before;
    memset(&p, 0xA5, sizeof p);
    memcpy(&before, &p, sizeof p);
    size_t len = fresh_copy();
    WORK[100] ^= 0x10u;
    assert_int_equal(pdfs_policy_load(&p, WORK, len), PDFS_E_POLICY_CRC);
    assert_memory_equal(&p, &before, sizeof p);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_vectors_blob_loads),
        cmocka_unit_test(test_kernel_equals_reference_on_vectors),
        cmocka_unit_test(test_codes_out_is_optional),
        cmocka_unit_test(test_default_policy_is_the_vectors_policy),
        cmocka_unit_test(test_infer_rejects_bad_arguments),
        cmocka_unit_test(test_bad_crc_refused),
        cmocka_unit_test(test_bad_magic_refused),
        cmocka_unit_test(test_bad_version_refused),
        cmocka_unit_test(test_wrong_spec_refused),
        cmocka_unit_test(test_wrong_shape_refused),
        cmocka_unit_test(test_truncated_refused),
        cmocka_unit_test(test_too_large_refused),
        cmocka_unit_test(test_bad_values_refused),
        cmocka_unit_test(test_misaligned_blob_refused),
        cmocka_unit_test(test_refused_load_leaves_policy_untouched),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
