/*
 * MPU-6050 driver over the I2C HAL (InvenSense PS-MPU-6000A rev 3.4, RM-MPU-6000A rev 4.2).
 * Configuration: clock from the X gyro PLL, sleep cleared, DLPF_CFG 3 (44 Hz accel, 42 Hz
 * gyro, 1 kHz internal rate), sample rate divider 9 (100 Hz), accel +-4 g (8192 LSB/g), gyro
 * +-500 dps (65.5 LSB/dps). Every call returns an error when the device does not answer
 * (the HAL's deadline), never blocks.
 */
#ifndef PDFS_MPU6050_H
#define PDFS_MPU6050_H

#include <stdint.h>

#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_MPU6050_ADDR 0x68u /* AD0 low; 0x69 with AD0 high */

/* registers (RM-MPU-6000A section 3) */
#define MPU6050_REG_SMPLRT_DIV 0x19u
#define MPU6050_REG_CONFIG 0x1Au
#define MPU6050_REG_GYRO_CONFIG 0x1Bu
#define MPU6050_REG_ACCEL_CONFIG 0x1Cu
#define MPU6050_REG_ACCEL_XOUT_H 0x3Bu /* 14-byte burst: accel xyz, temp, gyro xyz (BE) */
#define MPU6050_REG_PWR_MGMT_1 0x6Bu
#define MPU6050_REG_WHO_AM_I 0x75u
#define MPU6050_WHO_AM_I_VALUE 0x68u
#define MPU6050_PWR1_SLEEP 0x40u
#define MPU6050_PWR1_DEVICE_RESET 0x80u
#define MPU6050_PWR1_CLKSEL_PLL_X 0x01u

#define PDFS_MPU6050_DLPF_CFG 3u
#define PDFS_MPU6050_SMPLRT_DIV 9u
#define PDFS_MPU6050_GYRO_FS_SEL 1u  /* +-500 dps */
#define PDFS_MPU6050_ACCEL_AFS_SEL 1u /* +-4 g */
#define PDFS_MPU6050_ACCEL_LSB_PER_G 8192u
#define PDFS_MPU6050_GYRO_LSB_PER_DPS_X10 655u

typedef struct {
    int16_t accel[3];
    int16_t temp;
    int16_t gyro[3];
} pdfs_mpu6050_raw_t;

typedef struct {
    uint8_t addr;
    uint8_t ready; /* init succeeded */
    uint32_t errors; /* failed transfers since init */
} pdfs_mpu6050_t;

/* Check WHO_AM_I, wake (clear SLEEP, PLL clock), set DLPF, rate, ranges, and read the
 * configuration back. PDFS_E_DEVICE if WHO_AM_I or a read-back is wrong; HAL errors as is. */
PDFS_MUST_CHECK int pdfs_mpu6050_init(pdfs_mpu6050_t *dev, uint8_t addr);
/* One 14-byte burst from ACCEL_XOUT_H. */
PDFS_MUST_CHECK int pdfs_mpu6050_read(pdfs_mpu6050_t *dev, pdfs_mpu6050_raw_t *out);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_MPU6050_H */
