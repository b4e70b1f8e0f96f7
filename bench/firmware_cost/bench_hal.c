/*
 * The HAL under the benchmark: the hal.h functions the core calls, as plain memory
 * operations (no peripherals in unicorn). I2C transfers copy from register images of an
 * MPU-6050 and an INA219 (so the real drivers run their real code paths), the UART write
 * copies into a ring like the board's, time is the bench's counter. Their own cost is a
 * few dozen instructions per call and is included in the figures; bus wait time is not
 * (the board's polled I2C spins for the bus time: that is waiting, not work).
 */
#include <string.h>

#include "hal/hal.h"

extern uint32_t g_now_us;

static uint8_t mpu_regs[128];
static uint8_t mpu_ptr;
static uint16_t ina_regs[6];
static uint8_t ina_ptr;
static uint8_t tx_ring[HAL_UART_TX_RING];
static uint32_t tx_head, tx_tail;
static uint32_t flash_words[HAL_FLASH_POLICY_SIZE / 4u];

void bench_hal_reset(void)
{
    memset(mpu_regs, 0, sizeof mpu_regs);
    mpu_regs[0x75] = 0x68;
    mpu_regs[0x6B] = 0x40;
    static const uint8_t data[14] = {0x01, 0x20, 0xFF, 0x10, 0x20, 0x00, 0x0D, 0x48,
                                     0x00, 0x83, 0xFF, 0x7D, 0x07, 0x53};
    memcpy(&mpu_regs[0x3B], data, sizeof data);
    ina_regs[0] = 0x399F;
    ina_regs[2] = (uint16_t)((1850u << 3) | 2u); /* 7.4 V */
    ina_regs[3] = 4625;                          /* 9.25 W */
    ina_regs[4] = 12500;                         /* 1.25 A */
    tx_head = tx_tail = 0;
    memset(flash_words, 0xFF, sizeof flash_words);
}

uint32_t hal_time_us(void) { return g_now_us; }
uint32_t hal_time_ms(void) { return g_now_us / 1000u; }
uint32_t hal_irq_save(void) { return 0; }
void hal_irq_restore(uint32_t state) { (void)state; }
int hal_pwm_set_rate(uint32_t hz) { return (hz >= 50u && hz <= 333u) ? 0 : PDFS_E_ARG; }

int hal_i2c_write_read(uint8_t addr7, const uint8_t *w, size_t wn, uint8_t *r, size_t rn,
                       uint32_t timeout_us)
{
    (void)timeout_us;
    if (addr7 == 0x68u) {
        if (wn > 0u) {
            mpu_ptr = w[0];
            for (size_t i = 1; i < wn; i++) {
                mpu_regs[(mpu_ptr + i - 1u) & 0x7Fu] = w[i];
            }
        }
        for (size_t i = 0; i < rn; i++) {
            r[i] = mpu_regs[(mpu_ptr + i) & 0x7Fu];
        }
        return 0;
    }
    if (addr7 == 0x40u) {
        if (wn > 0u) {
            ina_ptr = w[0] < 6u ? w[0] : 0u;
            if (wn >= 3u && (ina_ptr == 0u || ina_ptr == 5u)) {
                ina_regs[ina_ptr] = (uint16_t)((w[1] << 8) | w[2]);
            }
        }
        for (size_t i = 0; i < rn; i++) {
            const uint16_t v = ina_regs[ina_ptr];
            r[i] = (i & 1u) ? (uint8_t)v : (uint8_t)(v >> 8);
        }
        return 0;
    }
    return PDFS_E_NACK;
}

int hal_uart_write(const uint8_t *buf, size_t n)
{
    if (n > HAL_UART_TX_RING - (tx_head - tx_tail)) {
        tx_tail = tx_head; /* the bench has no TX interrupt: drain instantly */
    }
    for (size_t i = 0; i < n; i++) {
        tx_ring[(tx_head + i) & (HAL_UART_TX_RING - 1u)] = buf[i];
    }
    tx_head += (uint32_t)n;
    return 0;
}

size_t hal_uart_tx_free(void) { return HAL_UART_TX_RING - (tx_head - tx_tail); }

const uint8_t *hal_flash_policy_base(void) { return (const uint8_t *)flash_words; }
int hal_flash_policy_erase(void) { return PDFS_E_FLASH; }
int hal_flash_policy_write(uint32_t offset, const void *data, size_t n)
{
    (void)offset;
    (void)data;
    (void)n;
    return PDFS_E_FLASH;
}
