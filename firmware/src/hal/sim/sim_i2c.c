/*
 * Simulated I2C1 at 400 kHz with two register-level devices (emul_mpu6050.c,
 * emul_ina219.c). A transfer costs its bus time on the CPU's clock (9 bit times per byte:
 * address, register pointer, data, plus the repeated-start address); a NACKing device
 * costs the address byte and returns PDFS_E_NACK; a hanging device (holding SCL low)
 * costs the whole timeout and returns PDFS_E_TIMEOUT, as the board HAL's deadlines do.
 */
#include "hal/hal.h"
#include "sim_internal.h"

#define BIT_NS 2500ull /* 400 kHz */
#define BYTE_NS (9ull * BIT_NS)

static sim_i2c_dev_t *find(uint8_t addr)
{
    if (g_sim_mpu.bus.addr == addr) {
        return &g_sim_mpu.bus;
    }
    if (g_sim_ina.bus.addr == addr) {
        return &g_sim_ina.bus;
    }
    return NULL;
}

int hal_i2c_write_read(uint8_t addr7, const uint8_t *w, size_t wn, uint8_t *r, size_t rn,
                       uint32_t timeout_us)
{
    if ((wn > 0u && w == NULL) || (rn > 0u && r == NULL) || (wn == 0u && rn == 0u)) {
        return PDFS_E_ARG;
    }
    sim_i2c_dev_t *d = find(addr7);
    if (d != NULL && d->fault == PDFS_SIM_FAULT_HANG) {
        sim_clock_consume_ns((uint64_t)timeout_us * 1000ull);
        return PDFS_E_TIMEOUT;
    }
    if (d == NULL || d->fault == PDFS_SIM_FAULT_NACK) {
        sim_clock_consume_ns(BYTE_NS);
        return PDFS_E_NACK;
    }
    const uint64_t cost = BYTE_NS * (uint64_t)(1u + wn + (rn > 0u ? 1u + rn : 0u));
    if (cost > (uint64_t)timeout_us * 1000ull) {
        sim_clock_consume_ns((uint64_t)timeout_us * 1000ull);
        return PDFS_E_TIMEOUT; /* a transfer longer than its deadline */
    }
    sim_clock_consume_ns(cost);
    d->transfers++;
    if (wn > 0u && !d->write(d, w, wn)) {
        return PDFS_E_NACK;
    }
    if (rn > 0u) {
        d->read(d, r, rn);
    }
    return 0;
}
