/*
 * Simulated flash policy sector (board: sector 4, 64 KiB), kept in RAM and written through
 * to a file so that it survives emulator runs (pdfs_sim_init(flash_path)). Flash semantics:
 * erase sets every byte to 0xFF; programming can only clear bits (new = old & data), and
 * the HAL verifies what it wrote, so programming over non-erased bytes fails with
 * PDFS_E_FLASH like the board's verify. Test hook: pdfs_sim_flash_fail_next().
 */
#include <stdio.h>
#include <string.h>

#include "hal/hal.h"
#include "sim_internal.h"

static uint32_t g_flash_words[HAL_FLASH_POLICY_SIZE / 4u];
#define FLASH ((uint8_t *)g_flash_words)
static FILE *g_file;
static int g_fail_program, g_fail_erase;

static int sync_file(uint32_t offset, size_t n)
{
    if (g_file == NULL) {
        return 0;
    }
    if (fseek(g_file, (long)offset, SEEK_SET) != 0 || fwrite(FLASH + offset, 1, n, g_file) != n ||
        fflush(g_file) != 0) {
        return PDFS_E_FLASH;
    }
    return 0;
}

int sim_flash_open(const char *path)
{
    memset(FLASH, 0xFF, HAL_FLASH_POLICY_SIZE);
    g_fail_program = g_fail_erase = 0;
    if (path == NULL) {
        return 0;
    }
    g_file = fopen(path, "r+b");
    if (g_file != NULL) {
        const size_t got = fread(FLASH, 1, HAL_FLASH_POLICY_SIZE, g_file);
        if (got != HAL_FLASH_POLICY_SIZE) {
            /* a short or foreign file: start erased and give it the right size */
            memset(FLASH, 0xFF, HAL_FLASH_POLICY_SIZE);
            return sync_file(0, HAL_FLASH_POLICY_SIZE);
        }
        return 0;
    }
    g_file = fopen(path, "w+b");
    if (g_file == NULL) {
        return PDFS_E_FLASH;
    }
    return sync_file(0, HAL_FLASH_POLICY_SIZE);
}

void sim_flash_close(void)
{
    if (g_file != NULL) {
        fclose(g_file);
        g_file = NULL;
    }
}

const uint8_t *hal_flash_policy_base(void)
{
    return FLASH;
}

int hal_flash_policy_erase(void)
{
    /* board: a 64 KiB sector takes ~0.5-1.1 s; the CPU stalls on flash meanwhile */
    sim_clock_consume_ns(550000000ull);
    if (g_fail_erase > 0) {
        g_fail_erase--;
        return PDFS_E_FLASH;
    }
    memset(FLASH, 0xFF, HAL_FLASH_POLICY_SIZE);
    return sync_file(0, HAL_FLASH_POLICY_SIZE);
}

int hal_flash_policy_write(uint32_t offset, const void *data, size_t n)
{
    if ((offset % 4u) != 0u || (n % 4u) != 0u || offset > HAL_FLASH_POLICY_SIZE ||
        n > HAL_FLASH_POLICY_SIZE - offset) {
        return PDFS_E_ARG;
    }
    const uint8_t *src = (const uint8_t *)data;
    sim_clock_consume_ns((uint64_t)(n / 4u) * 16000ull); /* ~16 us per word (x32 programming) */
    for (size_t i = 0; i < n; i++) {
        FLASH[offset + i] &= src[i];
    }
    if (g_fail_program > 0) {
        g_fail_program--;
        FLASH[offset] &= 0x00u; /* a word that did not program as asked */
        (void)sync_file(offset, n);
        return PDFS_E_FLASH;
    }
    if (sync_file(offset, n) != 0) {
        return PDFS_E_FLASH;
    }
    return memcmp(FLASH + offset, src, n) == 0 ? 0 : PDFS_E_FLASH;
}

void pdfs_sim_flash_fail_next(int program_ops, int erase_ops)
{
    g_fail_program = program_ops;
    g_fail_erase = erase_ops;
}
