/*
 * I2C1 master, 400 kHz fast mode, polled, every wait bounded by a deadline (hal.h):
 * start condition, address, data and stop each wait on a status flag until
 * `timeout_us` after the call, then give up with PDFS_E_TIMEOUT; an address or data NACK
 * (AF) is PDFS_E_NACK; BERR / ARLO are PDFS_E_BUS. After any error the master sends STOP,
 * and if the bus stays busy (a slave holding SDA or SCL low) the peripheral is reset and
 * reconfigured, so the next transfer starts clean. Reading follows RM0383 18.3.3
 * ("Master receiver"): 1 byte (ACK off and STOP with interrupts masked around the ADDR
 * clear), 2 bytes (POS), N > 2 (BTF before the last three).
 */
#include <stdbool.h>
#include <stdint.h>

#include "board.h"
#include "hal/hal.h"
#include "stm32f411_regs.h"

#define I2C_FAST_HZ 400000u

static void i2c_configure(void)
{
    /* timing from PCLK1 as the clock tree runs (board.h; 18.6.2, 18.6.8, 18.6.9): FREQ in
     * MHz (2..50); fast mode, duty 2: Thigh + Tlow = 3 CCR / PCLK1, CCR rounded up so the
     * bus never exceeds 400 kHz (50 MHz: 42 -> 397 kHz; 16 MHz: 14 -> 381 kHz; 8 MHz: 7);
     * TRISE = 300 ns x PCLK1 + 1 (50 MHz: 16) */
    const uint32_t pclk1 = board_clocks()->pclk1_hz;
    uint32_t mhz = pclk1 / 1000000u;
    mhz = mhz < 2u ? 2u : (mhz > 50u ? 50u : mhz);
    uint32_t ccr = (pclk1 + 3u * I2C_FAST_HZ - 1u) / (3u * I2C_FAST_HZ);
    ccr = ccr < 1u ? 1u : (ccr > 0xFFFu ? 0xFFFu : ccr);
    I2C_CR1 = 0;
    I2C_CR2 = mhz; /* FREQ, MHz */
    I2C_CCR = I2C_CCR_FS | ccr;
    I2C_TRISE = mhz * 300u / 1000u + 1u;
    I2C_CR1 = I2C_CR1_PE;
}

void board_i2c_init(void)
{
    RCC_APB1ENR |= RCC_APB1ENR_I2C1;
    RCC_APB1RSTR |= RCC_APB1RSTR_I2C1;
    RCC_APB1RSTR &= ~RCC_APB1RSTR_I2C1;
    i2c_configure();
}

typedef struct {
    uint32_t t0, timeout_us;
} deadline_t;

static bool expired(const deadline_t *d)
{
    return (uint32_t)(hal_time_us() - d->t0) >= d->timeout_us;
}

/* wait until SR1 has any of `mask`; error on AF / BERR / ARLO or the deadline */
static int wait_sr1(uint32_t mask, const deadline_t *d)
{
    for (;;) {
        const uint32_t sr1 = I2C_SR1;
        if (sr1 & I2C_SR1_AF) {
            return PDFS_E_NACK;
        }
        if (sr1 & (I2C_SR1_BERR | I2C_SR1_ARLO)) {
            return PDFS_E_BUS;
        }
        if (sr1 & mask) {
            return 0;
        }
        if (expired(d)) {
            return PDFS_E_TIMEOUT;
        }
    }
}

static void recover(void)
{
    I2C_CR1 |= I2C_CR1_STOP;
    I2C_SR1 = 0; /* clear AF / BERR / ARLO (rc_w0) */
    for (uint32_t i = 0; i < 2000u && (I2C_SR2 & I2C_SR2_BUSY); i++) {
    }
    if (I2C_SR2 & I2C_SR2_BUSY) {
        I2C_CR1 = I2C_CR1_SWRST; /* stuck: reset the peripheral (18.6.1) */
        I2C_CR1 = 0;
        i2c_configure();
    }
    I2C_CR1 &= ~(I2C_CR1_POS | I2C_CR1_ACK);
}

static int start_addr(uint8_t addr_rw, const deadline_t *d)
{
    int rc;
    I2C_CR1 |= I2C_CR1_START;
    if ((rc = wait_sr1(I2C_SR1_SB, d)) != 0) {
        return rc;
    }
    I2C_DR = addr_rw;
    return wait_sr1(I2C_SR1_ADDR, d);
}

static inline void clear_addr(void)
{
    (void)I2C_SR1;
    (void)I2C_SR2;
}

static int xfer(uint8_t addr7, const uint8_t *w, size_t wn, uint8_t *r, size_t rn,
                const deadline_t *d)
{
    int rc;
    /* wait for a free bus (another master or a slave still holding it) */
    while (I2C_SR2 & I2C_SR2_BUSY) {
        if (expired(d)) {
            return PDFS_E_TIMEOUT;
        }
    }
    if (wn > 0u) {
        if ((rc = start_addr((uint8_t)(addr7 << 1), d)) != 0) {
            return rc;
        }
        clear_addr();
        for (size_t i = 0; i < wn; i++) {
            if ((rc = wait_sr1(I2C_SR1_TXE, d)) != 0) {
                return rc;
            }
            I2C_DR = w[i];
        }
        if ((rc = wait_sr1(I2C_SR1_BTF, d)) != 0) {
            return rc;
        }
    }
    if (rn == 0u) {
        I2C_CR1 |= I2C_CR1_STOP;
        return 0;
    }
    /* (repeated) start, read */
    if (rn == 2u) {
        I2C_CR1 |= I2C_CR1_POS | I2C_CR1_ACK;
    } else {
        I2C_CR1 |= I2C_CR1_ACK;
    }
    if ((rc = start_addr((uint8_t)((addr7 << 1) | 1u), d)) != 0) {
        return rc;
    }
    if (rn == 1u) {
        const uint32_t irq = hal_irq_save();
        I2C_CR1 &= ~I2C_CR1_ACK;
        clear_addr();
        I2C_CR1 |= I2C_CR1_STOP;
        hal_irq_restore(irq);
        if ((rc = wait_sr1(I2C_SR1_RXNE, d)) != 0) {
            return rc;
        }
        r[0] = (uint8_t)I2C_DR;
        return 0;
    }
    if (rn == 2u) {
        const uint32_t irq = hal_irq_save();
        clear_addr();
        I2C_CR1 &= ~I2C_CR1_ACK;
        hal_irq_restore(irq);
        if ((rc = wait_sr1(I2C_SR1_BTF, d)) != 0) {
            return rc;
        }
        I2C_CR1 |= I2C_CR1_STOP;
        r[0] = (uint8_t)I2C_DR;
        r[1] = (uint8_t)I2C_DR;
        I2C_CR1 &= ~I2C_CR1_POS;
        return 0;
    }
    clear_addr();
    size_t i = 0;
    while (rn - i > 3u) {
        if ((rc = wait_sr1(I2C_SR1_RXNE, d)) != 0) {
            return rc;
        }
        r[i++] = (uint8_t)I2C_DR;
    }
    /* three left: N-2 in DR, N-1 in the shift register once BTF is set */
    if ((rc = wait_sr1(I2C_SR1_BTF, d)) != 0) {
        return rc;
    }
    I2C_CR1 &= ~I2C_CR1_ACK;
    r[i++] = (uint8_t)I2C_DR;
    if ((rc = wait_sr1(I2C_SR1_BTF, d)) != 0) {
        return rc;
    }
    I2C_CR1 |= I2C_CR1_STOP;
    r[i++] = (uint8_t)I2C_DR;
    if ((rc = wait_sr1(I2C_SR1_RXNE, d)) != 0) {
        return rc;
    }
    r[i] = (uint8_t)I2C_DR;
    return 0;
}

int hal_i2c_write_read(uint8_t addr7, const uint8_t *w, size_t wn, uint8_t *r, size_t rn,
                       uint32_t timeout_us)
{
    if ((wn > 0u && w == NULL) || (rn > 0u && r == NULL) || (wn == 0u && rn == 0u)) {
        return PDFS_E_ARG;
    }
    const deadline_t d = {hal_time_us(), timeout_us};
    const int rc = xfer(addr7, w, wn, r, rn, &d);
    if (rc != 0) {
        recover();
    }
    return rc;
}
