/*
 * Flash sector 4 (0x08010000, 64 KiB) for the stored policy (hal.h; RM0383 3.5, 3.6).
 * Erase and program with PSIZE x32 (2.7-3.6 V), each operation waited on BSY with a
 * deadline, every error flag checked, and every programmed word read back. The sector is
 * outside the image (linker script: sectors 0-3), so erasing it never touches code.
 */
#include <string.h>

#include "hal/hal.h"
#include "stm32f411_regs.h"

#define ERASE_TIMEOUT_US 2000000u   /* 64 KiB sector, x32: typ 550 ms, max 1.1 s (DS 6.3.12) */
#define PROGRAM_TIMEOUT_US 1000u    /* one word: typ 16 us, max 100 us */

const uint8_t *hal_flash_policy_base(void)
{
    return (const uint8_t *)(uintptr_t)FLASH_POLICY_ADDR;
}

static void unlock(void)
{
    if (FLASH_CR & FLASH_CR_LOCK) {
        FLASH_KEYR = FLASH_KEY1;
        FLASH_KEYR = FLASH_KEY2;
    }
}

static void lock(void)
{
    FLASH_CR |= FLASH_CR_LOCK;
}

static int wait_done(uint32_t timeout_us)
{
    const uint32_t t0 = hal_time_us();
    while (FLASH_SR & FLASH_SR_BSY) {
        if ((uint32_t)(hal_time_us() - t0) >= timeout_us) {
            return PDFS_E_FLASH;
        }
    }
    const uint32_t err = FLASH_SR & FLASH_SR_ERRORS;
    FLASH_SR = err | FLASH_SR_EOP; /* rc_w1 */
    return err ? PDFS_E_FLASH : 0;
}

int hal_flash_policy_erase(void)
{
    unlock();
    FLASH_SR = FLASH_SR_ERRORS | FLASH_SR_EOP;
    int rc = wait_done(PROGRAM_TIMEOUT_US);
    if (rc == 0) {
        FLASH_CR = FLASH_CR_PSIZE_X32 | FLASH_CR_SER | (FLASH_POLICY_SECTOR << FLASH_CR_SNB_SHIFT);
        FLASH_CR |= FLASH_CR_STRT;
        rc = wait_done(ERASE_TIMEOUT_US);
        FLASH_CR &= ~(FLASH_CR_SER | (0xFu << FLASH_CR_SNB_SHIFT));
    }
    lock();
    if (rc == 0) {
        const uint32_t *p = (const uint32_t *)(uintptr_t)FLASH_POLICY_ADDR;
        for (uint32_t i = 0; i < HAL_FLASH_POLICY_SIZE / 4u; i++) {
            if (p[i] != 0xFFFFFFFFu) {
                return PDFS_E_FLASH;
            }
        }
    }
    return rc;
}

int hal_flash_policy_write(uint32_t offset, const void *data, size_t n)
{
    if ((offset % 4u) != 0u || (n % 4u) != 0u || offset > HAL_FLASH_POLICY_SIZE ||
        n > HAL_FLASH_POLICY_SIZE - offset) {
        return PDFS_E_ARG;
    }
    const uint8_t *src = (const uint8_t *)data;
    volatile uint32_t *dst = (volatile uint32_t *)(uintptr_t)(FLASH_POLICY_ADDR + offset);
    int rc = 0;
    unlock();
    FLASH_SR = FLASH_SR_ERRORS | FLASH_SR_EOP;
    FLASH_CR = FLASH_CR_PSIZE_X32 | FLASH_CR_PG;
    for (size_t i = 0; i < n / 4u && rc == 0; i++) {
        uint32_t word;
        memcpy(&word, src + 4u * i, 4u);
        dst[i] = word;
        rc = wait_done(PROGRAM_TIMEOUT_US);
        if (rc == 0 && dst[i] != word) {
            rc = PDFS_E_FLASH;
        }
    }
    FLASH_CR &= ~FLASH_CR_PG;
    lock();
    return rc;
}
