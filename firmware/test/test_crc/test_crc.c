/*
 * CRC and SHA-256 known answers. Expected values come from Python:
 *   zlib.crc32(data), binascii.crc_hqx(data, 0xFFFF) (= CRC-16/CCITT-FALSE) and
 *   hashlib.sha256(data) (the first three are the FIPS 180-4 examples).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "pdfs/crc.h"
#include "pdfs/sha256.h"

static const char check_input[] = "123456789";

static void test_crc32_check_value(void **state)
{
    (void)state;
    assert_int_equal(pdfs_crc32(check_input, 9), 0xCBF43926u);
}

static void test_crc16_check_value(void **state)
{
    (void)state;
    assert_int_equal(pdfs_crc16_ccitt(check_input, 9), 0x29B1u);
}

static void test_empty_input(void **state)
{
    (void)state;
    assert_int_equal(pdfs_crc32(NULL, 0), 0x00000000u);
    assert_int_equal(pdfs_crc16_ccitt(NULL, 0), 0xFFFFu);
}

static void test_zlib_vectors(void **state)
{
    (void)state;
    static const char fox[] = "The quick brown fox jumps over the lazy dog";
    uint8_t ramp[256];
    uint8_t zeros[32];
    uint8_t ones[32];
    for (unsigned i = 0; i < sizeof ramp; i++) {
        ramp[i] = (uint8_t)i;
    }
    memset(zeros, 0x00, sizeof zeros);
    memset(ones, 0xFF, sizeof ones);

    assert_int_equal(pdfs_crc32("a", 1), 0xE8B7BE43u);
    assert_int_equal(pdfs_crc32(fox, strlen(fox)), 0x414FA339u);
    assert_int_equal(pdfs_crc32(ramp, sizeof ramp), 0x29058C73u);
    assert_int_equal(pdfs_crc32(zeros, sizeof zeros), 0x190A55ADu);
    assert_int_equal(pdfs_crc32(ones, sizeof ones), 0xFF6CAB0Bu);

    assert_int_equal(pdfs_crc16_ccitt("a", 1), 0x9D77u);
    assert_int_equal(pdfs_crc16_ccitt(fox, strlen(fox)), 0x8FDDu);
    assert_int_equal(pdfs_crc16_ccitt(ramp, sizeof ramp), 0x3FBDu);
    assert_int_equal(pdfs_crc16_ccitt(zeros, sizeof zeros), 0xF14Cu);
    assert_int_equal(pdfs_crc16_ccitt(ones, sizeof ones), 0x75F8u);
}

static void test_incremental_equals_whole(void **state)
{
    (void)state;
    static const char fox[] = "The quick brown fox jumps over the lazy dog";
    const size_t n = strlen(fox);
    for (size_t split = 0; split <= n; split++) {
        uint32_t c32 = pdfs_crc32_update(0u, fox, split);
        c32 = pdfs_crc32_update(c32, fox + split, n - split);
        assert_int_equal(c32, 0x414FA339u);

        uint16_t c16 = pdfs_crc16_ccitt_update(PDFS_CRC16_INIT, fox, split);
        c16 = pdfs_crc16_ccitt_update(c16, fox + split, n - split);
        assert_int_equal(c16, 0x8FDDu);
    }
}

/* Bitwise references, straight from the polynomials: the byte tables of crc.c must give
 * the same register after every byte, for every byte value from every register state
 * class (a ramp of starting registers and a pseudo-random stream of 4096 bytes). */
static uint32_t crc32_bitwise(uint32_t crc, const uint8_t *p, size_t n)
{
    crc = ~crc;
    while (n-- > 0u) {
        crc ^= *p++;
        for (int k = 0; k < 8; k++) {
            crc = (crc & 1u) ? (crc >> 1) ^ 0xEDB88320u : crc >> 1;
        }
    }
    return ~crc;
}

static uint16_t crc16_bitwise(uint16_t crc, const uint8_t *p, size_t n)
{
    while (n-- > 0u) {
        crc = (uint16_t)(crc ^ ((uint16_t)*p++ << 8));
        for (int k = 0; k < 8; k++) {
            crc = (crc & 0x8000u) ? (uint16_t)((uint16_t)(crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

static void test_tables_equal_bitwise(void **state)
{
    (void)state;
    uint8_t buf[4096];
    uint32_t x = 0x12345678u;
    for (size_t i = 0; i < sizeof buf; i++) {
        x = x * 1664525u + 1013904223u;
        buf[i] = (uint8_t)(x >> 24);
    }
    for (unsigned b = 0; b < 256u; b++) {
        const uint8_t one = (uint8_t)b;
        for (uint32_t start = 0; start < 0x10000u; start += 0x1111u) {
            const uint32_t s32 = start * 0x00010001u ^ 0xA5A5A5A5u;
            assert_int_equal(pdfs_crc32_update(s32, &one, 1), crc32_bitwise(s32, &one, 1));
            assert_int_equal(pdfs_crc16_ccitt_update((uint16_t)start, &one, 1),
                             crc16_bitwise((uint16_t)start, &one, 1));
        }
    }
    for (size_t n = 0; n <= sizeof buf; n += 97u) {
        assert_int_equal(pdfs_crc32(buf, n), crc32_bitwise(0u, buf, n));
        assert_int_equal(pdfs_crc16_ccitt(buf, n), crc16_bitwise(PDFS_CRC16_INIT, buf, n));
    }
}

static void hex_digest(const uint8_t d[PDFS_SHA256_BYTES], char out[65])
{
    static const char hex[] = "0123456789abcdef";
    for (unsigned i = 0; i < PDFS_SHA256_BYTES; i++) {
        out[2u * i] = hex[d[i] >> 4];
        out[2u * i + 1u] = hex[d[i] & 0x0Fu];
    }
    out[64] = '\0';
}

static void test_sha256_known_answers(void **state)
{
    (void)state;
    static const char two_block[] = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
    uint8_t ramp[1280];
    for (unsigned i = 0; i < sizeof ramp; i++) {
        ramp[i] = (uint8_t)i;
    }
    uint8_t d[PDFS_SHA256_BYTES];
    char hex[65];
    pdfs_sha256("abc", 3, d);
    hex_digest(d, hex);
    assert_string_equal(hex, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    pdfs_sha256(NULL, 0, d);
    hex_digest(d, hex);
    assert_string_equal(hex, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    pdfs_sha256(two_block, strlen(two_block), d);
    hex_digest(d, hex);
    assert_string_equal(hex, "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
    /* hashlib.sha256(bytes(range(256)) * 5), fed in uneven pieces */
    for (size_t step = 1; step <= 97u; step += 32u) {
        pdfs_sha256_t s;
        pdfs_sha256_init(&s);
        for (size_t i = 0; i < sizeof ramp; i += step) {
            pdfs_sha256_update(&s, ramp + i, i + step <= sizeof ramp ? step : sizeof ramp - i);
        }
        pdfs_sha256_final(&s, d);
        hex_digest(d, hex);
        assert_string_equal(hex, "d414b085826eb06778483ba35564dc849e643359f69ed9747878ba6e54985bed");
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crc32_check_value),
        cmocka_unit_test(test_crc16_check_value),
        cmocka_unit_test(test_empty_input),
        cmocka_unit_test(test_zlib_vectors),
        cmocka_unit_test(test_incremental_equals_whole),
        cmocka_unit_test(test_tables_equal_bitwise),
        cmocka_unit_test(test_sha256_known_answers),
    };
    return cmocka_run_group_tests_name("crc", tests, NULL, NULL);
}
