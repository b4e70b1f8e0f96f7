/*
 * Policy upload over the protocol (POLICY_BEGIN / CHUNK / COMMIT / REVERT) with the export
 * engineer's loader (pdfs_policy_load) as the validator: a good blob is stored in the flash
 * sector and survives resets and power cycles; bad CRC, bad magic, wrong version, spec or
 * shape, a non-finite value, a truncated upload, a too-large size and chunk offset errors are
 * refused with their NACK codes and the previous policy stays active; a flash failure and a
 * corrupted record fall back to the compiled-in policy.
 */
#include "../helpers/sim_harness.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "pdfs/policy.h"
#include "pdfs/sha256.h"

static char flash_path[64];
static uint32_t blob_words[(PDFS_POLICY_MAX_BYTES + 64u) / 4u];
static uint8_t *const blob = (uint8_t *)blob_words;

static int setup(void **state)
{
    (void)state;
    snprintf(flash_path, sizeof flash_path, "/tmp/pdfs_test_flash_%d.bin", (int)getpid());
    unlink(flash_path);
    h_boot_with(flash_path);
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    pdfs_sim_flash_fail_next(0, 0);
    unlink(flash_path);
    return 0;
}

/* a copy of the compiled-in blob, returns its length */
static size_t copy_default(void)
{
    memcpy(blob, pdfs_policy_default_blob, pdfs_policy_default_blob_len);
    return pdfs_policy_default_blob_len;
}

/* recompute the blob's own CRC field after an edit */
static void reseal(size_t len)
{
    pdfs_msg_wr_u32(blob + len - 4u, pdfs_crc32(blob, len - 4u));
}

/* after a payload edit: the policy hash (first 8 bytes of the payload's SHA-256) and the
 * blob's own CRC field, as `pdfs export` would write them */
static void rehash_reseal(size_t len)
{
    uint8_t digest[PDFS_SHA256_BYTES];
    pdfs_sha256(blob + 64, len - 68u, digest);
    memcpy(blob + 24, digest, 8);
    reseal(len);
}

/* first weight byte of layer 0: after mean, inv_std, clip, s_in, zp_in, s_y, zp_y, M, b */
#define W0_OFFSET (64u + 4u * 12u * 2u + 12u + 8u + 4u * 64u * 2u)

/* a valid policy different from the compiled-in one: one weight changed, hash and CRC
 * recomputed */
static size_t make_other_policy(void)
{
    const size_t len = copy_default();
    blob[W0_OFFSET] = (uint8_t)(blob[W0_OFFSET] + 1u);
    rehash_reseal(len);
    return len;
}

/* payload size of a pdfs-policy v1 blob (contracts.md 6) */
static uint32_t payload_size(const uint16_t *dims, unsigned n_layers)
{
    uint32_t size = 4u * dims[0] * 2u + 12u;
    for (unsigned l = 0; l < n_layers; l++) {
        const uint32_t in = dims[l], out = dims[l + 1u];
        size += 8u + 8u * out + ((in * out + 3u) & ~3u);
        if (l + 1u < n_layers) {
            size += 8u + 256u;
        }
    }
    return size + 4u * dims[n_layers] * 2u;
}

static size_t make_shape_12_32_32_3(void)
{
    const size_t len0 = copy_default();
    (void)len0;
    const uint16_t dims[4] = {12, 32, 32, 3};
    const uint32_t psize = payload_size(dims, 3);
    for (int i = 0; i < 4; i++) {
        pdfs_msg_wr_u16(blob + 34 + 2 * i, dims[i]);
    }
    pdfs_msg_wr_u32(blob + 48, psize);
    for (uint32_t off = 64; off < 64u + psize; off += 4u) {
        pdfs_msg_wr_f32(blob + off, 1.0f);
    }
    const size_t len = 64u + psize + 4u;
    reseal(len);
    return len;
}

static int begin(uint32_t size, uint32_t crc)
{
    uint8_t p[8];
    pdfs_msg_wr_u32(p, size);
    pdfs_msg_wr_u32(p + 4, crc);
    const pdfs_frame_t *r = h_request(PDFS_MSG_POLICY_BEGIN, p, 8);
    return r->type == PDFS_MSG_ACK ? 0 : -(int)r->payload[2];
}

static int chunk(uint32_t offset, const uint8_t *data, size_t n)
{
    uint8_t p[204];
    pdfs_msg_wr_u32(p, offset);
    memcpy(p + 4, data, n);
    const pdfs_frame_t *r = h_request(PDFS_MSG_POLICY_CHUNK, p, 4u + n);
    return r->type == PDFS_MSG_ACK ? 0 : -(int)r->payload[2];
}

static int commit(void)
{
    const uint8_t seq = h_send(PDFS_MSG_POLICY_COMMIT, NULL, 0);
    const pdfs_frame_t *r = h_wait_reply(PDFS_MSG_POLICY_COMMIT, seq, 3000); /* flash erase */
    assert_non_null(r);
    return r->type == PDFS_MSG_ACK ? 0 : -(int)r->payload[2];
}

/* full upload; crc as POLICY_BEGIN announces it; returns the commit result */
static int upload_n(const uint8_t *b, size_t len, size_t send_len, uint32_t crc)
{
    int rc = begin((uint32_t)len, crc);
    if (rc != 0) {
        return rc;
    }
    for (size_t off = 0; off < send_len; off += 200u) {
        const size_t n = send_len - off < 200u ? send_len - off : 200u;
        rc = chunk((uint32_t)off, b + off, n);
        assert_int_equal(rc, 0);
    }
    return commit();
}

static int upload(const uint8_t *b, size_t len)
{
    return upload_n(b, len, len, pdfs_crc32(b, len));
}

static void expect_active(int source, const uint8_t *hash8)
{
    const pdfs_msg_info_t info = h_hello();
    assert_int_equal(info.policy_source, source);
    assert_memory_equal(info.policy_hash, hash8, 8);
}

static void test_upload_persists_and_reverts(void **state)
{
    (void)state;
    const size_t len = make_other_policy();
    uint8_t hash[8];
    memcpy(hash, blob + 24, 8);
    expect_active(0, pdfs_policy_default_blob + 24);
    const size_t mark = H.n;
    assert_int_equal(upload(blob, len), 0);
    expect_active(1, hash);
    const long ev = h_find(PDFS_MSG_EVENT, PDFS_EVT_POLICY_ACTIVE, mark);
    assert_true(ev >= 0);
    assert_int_equal(pdfs_msg_rd_i32(H.frames[ev].payload + 6), 1);
    h_run_ms(20);
    assert_true(h_last_telemetry().flags & PDFS_FLAG_POLICY_FLASH);
    /* survives a reset and a power cycle of the emulator (the flash file) */
    pdfs_sim_reset(3);
    h_run_ms(20);
    expect_active(1, hash);
    h_boot_with(flash_path);
    expect_active(1, hash);
    /* the INFO CRC is the stored blob's own CRC field */
    assert_int_equal(h_hello().policy_crc32, pdfs_msg_rd_u32(blob + len - 4u));
    /* revert: the compiled-in policy, also after a reset */
    h_expect_ack(PDFS_MSG_POLICY_REVERT, NULL, 0);
    expect_active(0, pdfs_policy_default_blob + 24);
    pdfs_sim_reset(3);
    h_run_ms(20);
    expect_active(0, pdfs_policy_default_blob + 24);
}

static void test_begin_crc_forms(void **state)
{
    (void)state;
    const size_t len = make_other_policy();
    /* the blob's own CRC field is accepted in POLICY_BEGIN as well */
    assert_int_equal(upload_n(blob, len, len, pdfs_msg_rd_u32(blob + len - 4u)), 0);
    expect_active(1, blob + 24);
}

static void check_refused(int want, const uint8_t *b, size_t len)
{
    uint8_t hash_before[8];
    const pdfs_msg_info_t before = h_hello();
    memcpy(hash_before, before.policy_hash, 8);
    const int rc = upload(b, len);
    if (rc != want) {
        print_error("upload returned %d, want %d\n", rc, want);
    }
    assert_int_equal(rc, want);
    expect_active(before.policy_source, hash_before); /* the old policy stays */
}

static void test_validation_failures_keep_old_policy(void **state)
{
    (void)state;
    /* first a stored policy, so that "old" is the flash one */
    size_t len = make_other_policy();
    assert_int_equal(upload(blob, len), 0);

    len = copy_default();
    blob[0] = 'X';
    reseal(len);
    check_refused(PDFS_E_POLICY_MAGIC, blob, len);

    len = copy_default();
    pdfs_msg_wr_u16(blob + 4, 2); /* format version */
    reseal(len);
    check_refused(PDFS_E_POLICY_VERSION, blob, len);

    len = copy_default();
    memcpy(blob + 8, "obs_v2", 6);
    reseal(len);
    check_refused(PDFS_E_POLICY_SPEC, blob, len);

    /* a well-formed blob of another network (12-32-32-3): structurally consistent, CRC
     * right, but not the shape this firmware is built for */
    len = make_shape_12_32_32_3();
    check_refused(PDFS_E_POLICY_SHAPE, blob, len);

    /* dims edited without the payload (the byte count unchanged): another shape is
     * E_POLICY_SHAPE, whatever its size */
    len = copy_default();
    pdfs_msg_wr_u16(blob + 36, 32);
    reseal(len);
    check_refused(PDFS_E_POLICY_SHAPE, blob, len);

    /* a false policy hash with the CRC resealed: INFO would name the wrong policy */
    len = copy_default();
    blob[24] ^= 0xA5u;
    reseal(len);
    check_refused(PDFS_E_POLICY_HASH, blob, len);
    /* a payload edit without a new hash */
    len = copy_default();
    blob[W0_OFFSET] ^= 0x01u;
    reseal(len);
    check_refused(PDFS_E_POLICY_HASH, blob, len);

    len = copy_default();
    pdfs_msg_wr_f32(blob + 64, NAN); /* mean[0] */
    reseal(len);
    check_refused(PDFS_E_POLICY_VALUE, blob, len);

    len = copy_default();
    blob[100] ^= 0x01u; /* bit flip without a new CRC field: the blob's own CRC fails */
    check_refused(PDFS_E_POLICY_CRC, blob, len);

    /* POLICY_BEGIN announced another CRC */
    len = copy_default();
    assert_int_equal(upload_n(blob, len, len, 0x12345678u), PDFS_E_POLICY_CRC);
    expect_active(1, h_hello().policy_hash);

    /* payload size inconsistent with the dims */
    len = copy_default();
    pdfs_msg_wr_u32(blob + 48, pdfs_msg_rd_u32(blob + 48) - 4u);
    reseal(len);
    check_refused(PDFS_E_POLICY_TRUNCATED, blob, len);

    /* a truncated upload: commit before the last chunk */
    len = copy_default();
    const pdfs_msg_info_t before = h_hello();
    assert_int_equal(upload_n(blob, len, len - 100u, pdfs_crc32(blob, len)), PDFS_E_POLICY_TRUNCATED);
    const pdfs_msg_info_t after = h_hello();
    assert_memory_equal(after.policy_hash, before.policy_hash, 8);
    assert_int_equal(after.policy_source, 1);
}

static void test_upload_protocol_errors(void **state)
{
    (void)state;
    const size_t len = copy_default();
    assert_int_equal(begin(PDFS_POLICY_MAX_BYTES + 1u, 0), PDFS_E_POLICY_TOO_LARGE);
    assert_int_equal(begin(0, 0), PDFS_E_POLICY_TRUNCATED);   /* not even a header */
    assert_int_equal(begin(67, 0), PDFS_E_POLICY_TRUNCATED);
    /* no upload open */
    assert_int_equal(chunk(0, blob, 10), PDFS_E_STATE);
    assert_int_equal(commit(), PDFS_E_STATE);
    assert_int_equal(begin((uint32_t)len, pdfs_crc32(blob, len)), 0);
    assert_int_equal(chunk(4, blob + 4, 10), PDFS_E_OFFSET);   /* not the next offset */
    assert_int_equal(chunk(0, blob, 200), 0);
    assert_int_equal(chunk(0, blob, 200), PDFS_E_OFFSET);      /* a repeat (a new seq) */
    {
        /* E_OFFSET's detail is the offset the board expects next: the upload resumes there */
        uint8_t q[14];
        pdfs_msg_wr_u32(q, 600);
        memcpy(q + 4, blob + 600, 10);
        assert_int_equal(h_expect_nack(PDFS_MSG_POLICY_CHUNK, q, 14, 15), 200);
    }
    assert_int_equal(chunk(200, blob + 200, 200), 0);
    assert_int_equal(chunk((uint32_t)len - 4u, blob, 8), PDFS_E_OFFSET); /* past size */
    uint8_t p[4] = {0};
    (void)h_expect_nack(PDFS_MSG_POLICY_CHUNK, p, 4, 3); /* no data */
    /* a new BEGIN restarts the upload */
    assert_int_equal(begin((uint32_t)len, pdfs_crc32(blob, len)), 0);
    assert_int_equal(chunk(0, blob, 200), 0);
    /* a commit closes the upload whatever its result */
    assert_int_equal(commit(), PDFS_E_POLICY_TRUNCATED);
    assert_int_equal(chunk(200, blob + 200, 200), PDFS_E_STATE);
    /* a blob shorter than its header */
    assert_int_equal(upload(blob, 40), PDFS_E_POLICY_TRUNCATED);
    expect_active(0, pdfs_policy_default_blob + 24);
}

static void test_flash_failure(void **state)
{
    (void)state;
    size_t len = make_other_policy();
    assert_int_equal(upload(blob, len), 0);
    /* a program failure while storing a new one: E_FLASH, and the old record is gone, so
     * the compiled-in policy is active (never a view into a half-written sector) */
    blob[W0_OFFSET] = (uint8_t)(blob[W0_OFFSET] + 1u);
    rehash_reseal(len);
    pdfs_sim_flash_fail_next(1, 0);
    assert_int_equal(upload(blob, len), PDFS_E_FLASH);
    expect_active(0, pdfs_policy_default_blob + 24);
    pdfs_sim_reset(3);
    h_run_ms(20);
    expect_active(0, pdfs_policy_default_blob + 24);
    /* an erase failure */
    pdfs_sim_flash_fail_next(0, 1);
    assert_int_equal(upload(blob, len), PDFS_E_FLASH);
    expect_active(0, pdfs_policy_default_blob + 24);
}

static void test_corrupted_record_falls_back(void **state)
{
    (void)state;
    const size_t len = make_other_policy();
    assert_int_equal(upload(blob, len), 0);
    /* flip a byte of the stored blob in the flash file, then power-cycle */
    FILE *f = fopen(flash_path, "r+b");
    assert_non_null(f);
    assert_int_equal(fseek(f, 16 + 200, SEEK_SET), 0);
    const int c = fgetc(f);
    assert_int_equal(fseek(f, 16 + 200, SEEK_SET), 0);
    fputc(c ^ 0x40, f);
    fclose(f);
    h_boot_with(flash_path);
    expect_active(0, pdfs_policy_default_blob + 24);
}

static void test_upload_refused_during_trial(void **state)
{
    (void)state;
    uint8_t p[20];
    h_start(p, PDFS_MODE_OPEN_LOOP, 0, 0, 10000, 3000, 2000, 0);
    h_expect_ack(PDFS_MSG_START_TRIAL, p, 20);
    assert_int_equal(begin(1000, 0), PDFS_E_STATE);
    assert_int_equal(commit(), PDFS_E_STATE);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_upload_persists_and_reverts, setup, teardown),
        cmocka_unit_test_setup_teardown(test_begin_crc_forms, setup, teardown),
        cmocka_unit_test_setup_teardown(test_validation_failures_keep_old_policy, setup, teardown),
        cmocka_unit_test_setup_teardown(test_upload_protocol_errors, setup, teardown),
        cmocka_unit_test_setup_teardown(test_flash_failure, setup, teardown),
        cmocka_unit_test_setup_teardown(test_corrupted_record_falls_back, setup, teardown),
        cmocka_unit_test_setup_teardown(test_upload_refused_during_trial, setup, teardown),
    };
    return cmocka_run_group_tests_name("policy_upload", tests, NULL, NULL);
}
