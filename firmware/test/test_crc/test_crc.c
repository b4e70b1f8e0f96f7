/*
 * CRC known answers. Expected values come from Python:
 *   zlib.crc32(data) and binascii.crc_hqx(data, 0xFFFF) (= CRC-16/CCITT-FALSE).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "pdfs/crc.h"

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

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crc32_check_value),
        cmocka_unit_test(test_crc16_check_value),
        cmocka_unit_test(test_empty_input),
        cmocka_unit_test(test_zlib_vectors),
        cmocka_unit_test(test_incremental_equals_whole),
    };
    return cmocka_run_group_tests_name("crc", tests, NULL, NULL);
}
