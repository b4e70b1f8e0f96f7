/*
 * Host harness for the policy kernel (used by `pdfs export` and tests/export): loads a blob
 * with pdfs_policy_load and runs pdfs_policy_infer on raw observations.
 *
 *   policy_check BLOB OBS OUT
 *     BLOB  a pdfs-policy v1 file (models/policy.bin), or "-" for the compiled-in
 *           pdfs_policy_default_blob (the generated header policy.c was built with)
 *     OBS   N x dims[0] little-endian float32 (raw obs_v1 features), N >= 0
 *     OUT   written: per observation, float32 action[dims[L]] then int8 codes[sum of outs]
 *
 * Exit status: 0 done; 2 usage or I/O error; 3 the blob was refused (the error code,
 * negative as pdfs_err_t, is printed on stdout as "load: <code>").
 * Built with the firmware sources, never linked into the firmware.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pdfs/policy.h"

static uint32_t blob_words[(PDFS_POLICY_MAX_BYTES + 8u) / 4u];

static int fail(const char *what, const char *path)
{
    fprintf(stderr, "policy_check: %s %s\n", what, path);
    return 2;
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: policy_check BLOB OBS OUT\n");
        return 2;
    }
    const uint8_t *blob = pdfs_policy_default_blob;
    size_t len = pdfs_policy_default_blob_len;
    if (strcmp(argv[1], "-") != 0) {
        FILE *f = fopen(argv[1], "rb");
        if (f == NULL) {
            return fail("cannot open", argv[1]);
        }
        len = fread(blob_words, 1, sizeof blob_words, f);
        fclose(f);
        blob = (const uint8_t *)blob_words;
    }

    pdfs_policy_t pol;
    int rc = pdfs_policy_load(&pol, blob, len);
    if (rc != PDFS_OK) {
        printf("load: %d\n", rc);
        return 3;
    }
    const uint32_t d0 = pol.dims[0], dl = pol.dims[pol.n_layers];
    uint32_t n_codes = 0;
    for (uint32_t l = 0; l < pol.n_layers; l++) {
        n_codes += pol.dims[l + 1u];
    }

    FILE *in = fopen(argv[2], "rb");
    if (in == NULL) {
        return fail("cannot open", argv[2]);
    }
    FILE *out = fopen(argv[3], "wb");
    if (out == NULL) {
        fclose(in);
        return fail("cannot create", argv[3]);
    }
    float obs[PDFS_POLICY_MAX_WIDTH];
    float action[PDFS_POLICY_MAX_WIDTH];
    int8_t codes[PDFS_POLICY_MAX_WIDTH * PDFS_POLICY_MAX_LAYERS];
    unsigned long count = 0;
    while (fread(obs, sizeof(float), d0, in) == d0) {
        if (pdfs_policy_infer(&pol, obs, action, codes) != PDFS_OK) {
            fclose(in);
            fclose(out);
            return fail("pdfs_policy_infer failed on row of", argv[2]);
        }
        if (fwrite(action, sizeof(float), dl, out) != dl || fwrite(codes, 1, n_codes, out) != n_codes) {
            fclose(in);
            fclose(out);
            return fail("cannot write", argv[3]);
        }
        count++;
    }
    fclose(in);
    if (fclose(out) != 0) {
        return fail("cannot write", argv[3]);
    }
    printf("rows: %lu\n", count);
    return 0;
}
