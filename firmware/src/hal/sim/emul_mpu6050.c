/*
 * Register-level MPU-6050 model (in the style of Zephyr's emul_bmi160.c): it serves the
 * registers the real driver (core/mpu6050.c) reads and writes, from physical values the
 * emulator's plant sets (pdfs_sim_set_imu).
 *
 * Modelled (RM-MPU-6000A rev 4.2): WHO_AM_I (0x75) = 0x68; PWR_MGMT_1 (0x6B) resets to
 * 0x40 (SLEEP), DEVICE_RESET (bit 7) restores the reset values; while asleep the data
 * registers keep their last value; GYRO_CONFIG FS_SEL (bits 4:3) and ACCEL_CONFIG AFS_SEL
 * (bits 4:3) pick the scale; a read from ACCEL_XOUT_H latches all 14 data bytes at once
 * (burst coherent), big-endian, saturating at +-32767; the register pointer
 * auto-increments. Temperature: raw = (T - 36.53) * 340. Not modelled: the DLPF and the
 * sample-rate divider (the plant supplies band-limited values), FIFO, interrupts.
 */
#include <math.h>
#include <string.h>

#include "sim_internal.h"

#define G0 9.80665f
#define RAD2DEG 57.2957795131f

emul_mpu6050_t g_sim_mpu;

static const float k_accel_lsb[4] = {16384.0f, 8192.0f, 4096.0f, 2048.0f};
static const float k_gyro_lsb[4] = {131.0f, 65.5f, 32.8f, 16.4f};

static int16_t sat16(float x)
{
    if (!(x > -32768.0f)) {
        return -32768;
    }
    if (x > 32767.0f) {
        return 32767;
    }
    return (int16_t)lrintf(x);
}

static void put_be(uint8_t *p, int16_t v)
{
    p[0] = (uint8_t)((uint16_t)v >> 8);
    p[1] = (uint8_t)v;
}

static void mpu_reset(sim_i2c_dev_t *d)
{
    emul_mpu6050_t *m = (emul_mpu6050_t *)d;
    memset(m->regs, 0, sizeof m->regs);
    m->regs[0x6B] = 0x40; /* PWR_MGMT_1: SLEEP */
    m->regs[0x75] = 0x68; /* WHO_AM_I */
    m->ptr = 0;
}

static void latch_data(emul_mpu6050_t *m)
{
    if (m->regs[0x6B] & 0x40u) {
        return; /* asleep: the data registers are not updated */
    }
    const unsigned afs = (m->regs[0x1C] >> 3) & 3u;
    const unsigned fs = (m->regs[0x1B] >> 3) & 3u;
    for (int i = 0; i < 3; i++) {
        put_be(&m->regs[0x3B + 2 * i], sat16(m->accel_ms2[i] / G0 * k_accel_lsb[afs]));
        put_be(&m->regs[0x43 + 2 * i], sat16(m->gyro_rad_s[i] * RAD2DEG * k_gyro_lsb[fs]));
    }
    put_be(&m->regs[0x41], sat16((m->temp_c - 36.53f) * 340.0f));
}

static bool writable(uint8_t reg)
{
    return reg != 0x75u && !(reg >= 0x3Bu && reg <= 0x60u);
}

static bool mpu_write(sim_i2c_dev_t *d, const uint8_t *w, size_t n)
{
    emul_mpu6050_t *m = (emul_mpu6050_t *)d;
    m->ptr = (uint8_t)(w[0] & 0x7Fu);
    if (m->nack_reg_on && m->ptr == m->nack_reg) {
        return false;
    }
    for (size_t i = 1; i < n; i++) {
        const uint8_t reg = m->ptr;
        if (reg == 0x6Bu && (w[i] & 0x80u)) {
            mpu_reset(d); /* DEVICE_RESET */
        } else if (writable(reg)) {
            m->regs[reg] = w[i];
        }
        m->ptr = (uint8_t)((m->ptr + 1u) & 0x7Fu);
    }
    return true;
}

static void mpu_read(sim_i2c_dev_t *d, uint8_t *r, size_t n)
{
    emul_mpu6050_t *m = (emul_mpu6050_t *)d;
    if (m->ptr >= 0x3Bu && m->ptr <= 0x48u) {
        latch_data(m);
    }
    for (size_t i = 0; i < n; i++) {
        r[i] = m->regs[m->ptr];
        m->ptr = (uint8_t)((m->ptr + 1u) & 0x7Fu);
    }
}

void emul_mpu6050_setup(emul_mpu6050_t *m, uint8_t addr)
{
    memset(m, 0, sizeof *m);
    m->bus.addr = addr;
    m->bus.fault = PDFS_SIM_FAULT_NONE;
    m->bus.write = mpu_write;
    m->bus.read = mpu_read;
    m->bus.reset = mpu_reset;
    m->accel_ms2[2] = G0; /* at rest, level: +1 g on z */
    m->temp_c = 25.0f;
    mpu_reset(&m->bus);
}

void pdfs_sim_imu_nack_register(uint8_t reg, bool on)
{
    g_sim_mpu.nack_reg = reg;
    g_sim_mpu.nack_reg_on = on;
}
