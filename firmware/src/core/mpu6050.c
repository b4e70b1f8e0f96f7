/* MPU-6050 driver; see pdfs/mpu6050.h. */
#include "pdfs/mpu6050.h"

#include "hal/hal.h"

static int write_reg(pdfs_mpu6050_t *dev, uint8_t reg, uint8_t value)
{
    const uint8_t w[2] = {reg, value};
    const int rc = hal_i2c_write_read(dev->addr, w, 2, NULL, 0, HAL_I2C_TIMEOUT_US);
    if (rc != 0) {
        dev->errors++;
    }
    return rc;
}

static int read_regs(pdfs_mpu6050_t *dev, uint8_t reg, uint8_t *buf, size_t n)
{
    const int rc = hal_i2c_write_read(dev->addr, &reg, 1, buf, n, HAL_I2C_TIMEOUT_US);
    if (rc != 0) {
        dev->errors++;
    }
    return rc;
}

int pdfs_mpu6050_init(pdfs_mpu6050_t *dev, uint8_t addr)
{
    int rc;
    uint8_t v = 0;
    dev->addr = addr;
    dev->ready = 0;
    if ((rc = read_regs(dev, MPU6050_REG_WHO_AM_I, &v, 1)) != 0) {
        return rc;
    }
    /* WHO_AM_I holds bits 6:1 of the address, 0x68 whatever AD0 is (RM 4.32) */
    if (v != MPU6050_WHO_AM_I_VALUE) {
        return PDFS_E_DEVICE;
    }
    /* out of SLEEP (set at power-on, RM 4.28), clock from the X gyro PLL (recommended) */
    if ((rc = write_reg(dev, MPU6050_REG_PWR_MGMT_1, MPU6050_PWR1_CLKSEL_PLL_X)) != 0) {
        return rc;
    }
    const uint8_t config[4] = {
        PDFS_MPU6050_SMPLRT_DIV,              /* 0x19: 1 kHz / (1 + 9) = 100 Hz */
        PDFS_MPU6050_DLPF_CFG,                /* 0x1A: DLPF 44 / 42 Hz */
        (uint8_t)(PDFS_MPU6050_GYRO_FS_SEL << 3),  /* 0x1B */
        (uint8_t)(PDFS_MPU6050_ACCEL_AFS_SEL << 3), /* 0x1C */
    };
    for (uint8_t i = 0; i < 4; i++) {
        if ((rc = write_reg(dev, (uint8_t)(MPU6050_REG_SMPLRT_DIV + i), config[i])) != 0) {
            return rc;
        }
    }
    uint8_t back[4];
    if ((rc = read_regs(dev, MPU6050_REG_SMPLRT_DIV, back, 4)) != 0) {
        return rc;
    }
    if ((rc = read_regs(dev, MPU6050_REG_PWR_MGMT_1, &v, 1)) != 0) {
        return rc;
    }
    for (int i = 0; i < 4; i++) {
        if (back[i] != config[i]) {
            return PDFS_E_DEVICE;
        }
    }
    if ((v & (MPU6050_PWR1_SLEEP | 0x07u)) != MPU6050_PWR1_CLKSEL_PLL_X) {
        return PDFS_E_DEVICE;
    }
    dev->ready = 1;
    return 0;
}

static inline int16_t be16(const uint8_t *p)
{
    return (int16_t)(((uint16_t)p[0] << 8) | p[1]);
}

int pdfs_mpu6050_read(pdfs_mpu6050_t *dev, pdfs_mpu6050_raw_t *out)
{
    uint8_t b[14];
    const int rc = read_regs(dev, MPU6050_REG_ACCEL_XOUT_H, b, sizeof b);
    if (rc != 0) {
        return rc;
    }
    for (int i = 0; i < 3; i++) {
        out->accel[i] = be16(b + 2 * i);
        out->gyro[i] = be16(b + 8 + 2 * i);
    }
    out->temp = be16(b + 6);
    return 0;
}
