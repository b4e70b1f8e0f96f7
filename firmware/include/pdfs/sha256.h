/*
 * SHA-256 (FIPS 180-4), for the policy hash: the blob header's 8-byte policy hash is the
 * first 8 bytes of SHA-256 of the payload (docs/contracts.md section 6), and the board checks
 * it over the bytes it received before it accepts a blob (NACK E_POLICY_HASH otherwise).
 * Incremental, no allocation, no tables in RAM (the 64 round constants live in flash);
 * the caller owns the context. Header-only (static inline, FIPS 180-4 sections 4.1.2, 4.2.2,
 * 5.1.1, 6.2): policy.c uses it, and the export checks compile policy.c with crc.c alone
 * (training/pdfs_train/export/c_check.py, arm_check.py), so it must bring its own hash.
 * Known answers: firmware/test/test_crc (the FIPS 180-4 examples "abc", the empty string and
 * the 448-bit two-block message).
 */
#ifndef PDFS_SHA256_H
#define PDFS_SHA256_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_SHA256_BYTES 32u

typedef struct {
    uint32_t h[8];
    uint64_t n_bytes;   /* bytes hashed so far */
    uint8_t block[64];  /* the partial block */
    uint32_t fill;      /* bytes in block */
} pdfs_sha256_t;

/* Built with AddressSanitizer (the fuzz targets, scripts/fuzz_firmware.sh), the compression
 * is left uninstrumented: it reads only the context's own 64-byte block and its local
 * schedule, at constant indices, so there is nothing for ASan to find in it; the caller's
 * bytes are checked where pdfs_sha256_update copies them in. Instrumented, it was a tenth of
 * fuzz_commands's time. The rotation carries it too, or it would not be inlined into the
 * compression. Empty everywhere else (the board, the tests). */
#if defined(__SANITIZE_ADDRESS__)
#define PDFS_SHA256_NO_ASAN_ __attribute__((no_sanitize("address")))
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define PDFS_SHA256_NO_ASAN_ __attribute__((no_sanitize("address")))
#endif
#endif
#ifndef PDFS_SHA256_NO_ASAN_
#define PDFS_SHA256_NO_ASAN_
#endif

PDFS_SHA256_NO_ASAN_ static inline uint32_t pdfs_sha256_rotr32_(uint32_t x, unsigned n)
{
    return (x >> n) | (x << (32u - n));
}

PDFS_SHA256_NO_ASAN_ static inline void pdfs_sha256_compress_(uint32_t h[8], const uint8_t b[64])
{
    static const uint32_t K[64] = {
        0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u,
        0xab1c5ed5u, 0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu,
        0x9bdc06a7u, 0xc19bf174u, 0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu,
        0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau, 0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u,
        0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u, 0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu,
        0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u, 0xa2bfe8a1u, 0xa81a664bu,
        0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u, 0x19a4c116u,
        0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
        0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u,
        0xc67178f2u,
    };
    uint32_t w[64];
    for (unsigned t = 0; t < 16u; t++) {
        w[t] = ((uint32_t)b[4u * t] << 24) | ((uint32_t)b[4u * t + 1u] << 16) |
               ((uint32_t)b[4u * t + 2u] << 8) | (uint32_t)b[4u * t + 3u];
    }
    for (unsigned t = 16; t < 64u; t++) {
        const uint32_t w15 = w[t - 15u], w2 = w[t - 2u];
        const uint32_t s0 = pdfs_sha256_rotr32_(w15, 7) ^ pdfs_sha256_rotr32_(w15, 18) ^ (w15 >> 3);
        const uint32_t s1 = pdfs_sha256_rotr32_(w2, 17) ^ pdfs_sha256_rotr32_(w2, 19) ^ (w2 >> 10);
        w[t] = w[t - 16u] + s0 + w[t - 7u] + s1;
    }
    uint32_t a = h[0], bb = h[1], c = h[2], d = h[3], e = h[4], f = h[5], g = h[6], hh = h[7];
    for (unsigned t = 0; t < 64u; t++) {
        const uint32_t sig1 =
            pdfs_sha256_rotr32_(e, 6) ^ pdfs_sha256_rotr32_(e, 11) ^ pdfs_sha256_rotr32_(e, 25);
        const uint32_t sig0 =
            pdfs_sha256_rotr32_(a, 2) ^ pdfs_sha256_rotr32_(a, 13) ^ pdfs_sha256_rotr32_(a, 22);
        const uint32_t t1 = hh + sig1 + ((e & f) ^ (~e & g)) + K[t] + w[t];
        const uint32_t t2 = sig0 + ((a & bb) ^ (a & c) ^ (bb & c));
        hh = g;
        g = f;
        f = e;
        e = d + t1;
        d = c;
        c = bb;
        bb = a;
        a = t1 + t2;
    }
    h[0] += a;
    h[1] += bb;
    h[2] += c;
    h[3] += d;
    h[4] += e;
    h[5] += f;
    h[6] += g;
    h[7] += hh;
}

static inline void pdfs_sha256_init(pdfs_sha256_t *s)
{
    static const uint32_t h0[8] = {0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
                                   0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u};
    memcpy(s->h, h0, sizeof h0);
    s->n_bytes = 0;
    s->fill = 0;
}

static inline void pdfs_sha256_update(pdfs_sha256_t *s, const void *data, size_t len)
{
    const uint8_t *p = (const uint8_t *)data;
    s->n_bytes += len;
    while (len > 0u) {
        const size_t take = (64u - s->fill) < len ? (64u - s->fill) : len;
        memcpy(s->block + s->fill, p, take);
        s->fill += (uint32_t)take;
        p += take;
        len -= take;
        if (s->fill == 64u) {
            pdfs_sha256_compress_(s->h, s->block);
            s->fill = 0;
        }
    }
}

static inline void pdfs_sha256_final(pdfs_sha256_t *s, uint8_t digest[PDFS_SHA256_BYTES])
{
    const uint64_t bits = s->n_bytes * 8u;
    s->block[s->fill++] = 0x80u;
    if (s->fill > 56u) {
        memset(s->block + s->fill, 0, 64u - s->fill);
        pdfs_sha256_compress_(s->h, s->block);
        s->fill = 0;
    }
    memset(s->block + s->fill, 0, 56u - s->fill);
    for (unsigned i = 0; i < 8u; i++) {
        s->block[56u + i] = (uint8_t)(bits >> (56u - 8u * i));
    }
    pdfs_sha256_compress_(s->h, s->block);
    for (unsigned i = 0; i < 8u; i++) {
        digest[4u * i] = (uint8_t)(s->h[i] >> 24);
        digest[4u * i + 1u] = (uint8_t)(s->h[i] >> 16);
        digest[4u * i + 2u] = (uint8_t)(s->h[i] >> 8);
        digest[4u * i + 3u] = (uint8_t)s->h[i];
    }
}

static inline void pdfs_sha256(const void *data, size_t len, uint8_t digest[PDFS_SHA256_BYTES])
{
    pdfs_sha256_t s;
    pdfs_sha256_init(&s);
    pdfs_sha256_update(&s, data, len);
    pdfs_sha256_final(&s, digest);
}

#ifdef __cplusplus
}
#endif
#endif /* PDFS_SHA256_H */
