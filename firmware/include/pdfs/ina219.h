/*
 * INA219 power monitor driver over the I2C HAL (TI SBOS448G). Configuration: bus range 16 V,
 * PGA /8 (+-320 mV shunt), 12-bit bus and shunt ADC, continuous. Shunt 0.1 ohm (the common
 * module), current LSB 0.1 mA -> calibration = trunc(0.04096 / (0.0001 A * 0.1 ohm)) = 4096,
 * power LSB = 20 x current LSB = 2 mW (datasheet 8.5.1). Registers are big-endian.
 */
#ifndef PDFS_INA219_H
#define PDFS_INA219_H

#include <stdint.h>

#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_INA219_ADDR 0x40u

#define INA219_REG_CONFIG 0x00u
#define INA219_REG_SHUNT 0x01u
#define INA219_REG_BUS 0x02u
#define INA219_REG_POWER 0x03u
#define INA219_REG_CURRENT 0x04u
#define INA219_REG_CALIBRATION 0x05u
#define INA219_CONFIG_RESET 0x8000u
#define INA219_CONFIG_DEFAULT 0x399Fu /* power-on value */
/* BRNG=0 (16 V), PG=11 (/8), BADC=0011, SADC=0011 (12 bit), MODE=111 */
#define PDFS_INA219_CONFIG 0x199Fu
#define PDFS_INA219_SHUNT_OHM 0.1f
#define PDFS_INA219_CURRENT_LSB_A 0.0001f
#define PDFS_INA219_CALIBRATION 4096u
#define PDFS_INA219_POWER_LSB_MW 2u

typedef struct {
    uint16_t bus_mv;       /* bus voltage, mV (4 mV resolution) */
    int16_t current_0p1ma; /* current, 0.1 mA */
    uint16_t power_mw;     /* power, mW (2 mW resolution) */
    uint8_t overflow;      /* OVF: the math overflowed (current/power invalid) */
} pdfs_ina219_raw_t;

typedef struct {
    uint8_t addr;
    uint8_t ready;
    uint32_t errors;
} pdfs_ina219_t;

/* Write configuration and calibration, read both back: PDFS_E_DEVICE on a mismatch. */
PDFS_MUST_CHECK int pdfs_ina219_init(pdfs_ina219_t *dev, uint8_t addr);
/* Bus voltage, current and power registers. A calibration register that reads 0 (the
 * device was reset behind our back) is PDFS_E_DEVICE: the caller re-initialises. */
PDFS_MUST_CHECK int pdfs_ina219_read(pdfs_ina219_t *dev, pdfs_ina219_raw_t *out);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_INA219_H */
