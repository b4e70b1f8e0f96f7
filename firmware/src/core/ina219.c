/* INA219 driver; see pdfs/ina219.h. */
#include "pdfs/ina219.h"

#include "hal/hal.h"

static int write_reg(pdfs_ina219_t *dev, uint8_t reg, uint16_t value)
{
    const uint8_t w[3] = {reg, (uint8_t)(value >> 8), (uint8_t)value};
    const int rc = hal_i2c_write_read(dev->addr, w, 3, NULL, 0, HAL_I2C_TIMEOUT_US);
    if (rc != 0) {
        dev->errors++;
    }
    return rc;
}

static int read_reg(pdfs_ina219_t *dev, uint8_t reg, uint16_t *value)
{
    uint8_t b[2];
    const int rc = hal_i2c_write_read(dev->addr, &reg, 1, b, 2, HAL_I2C_TIMEOUT_US);
    if (rc != 0) {
        dev->errors++;
        return rc;
    }
    *value = (uint16_t)(((uint16_t)b[0] << 8) | b[1]);
    return 0;
}

int pdfs_ina219_init(pdfs_ina219_t *dev, uint8_t addr)
{
    int rc;
    uint16_t v = 0;
    dev->addr = addr;
    dev->ready = 0;
    if ((rc = write_reg(dev, INA219_REG_CONFIG, PDFS_INA219_CONFIG)) != 0) {
        return rc;
    }
    if ((rc = write_reg(dev, INA219_REG_CALIBRATION, PDFS_INA219_CALIBRATION)) != 0) {
        return rc;
    }
    if ((rc = read_reg(dev, INA219_REG_CONFIG, &v)) != 0) {
        return rc;
    }
    if (v != PDFS_INA219_CONFIG) {
        return PDFS_E_DEVICE;
    }
    if ((rc = read_reg(dev, INA219_REG_CALIBRATION, &v)) != 0) {
        return rc;
    }
    /* bit 0 of the calibration register is read-only 0 (datasheet 8.6.3.6) */
    if (v != (PDFS_INA219_CALIBRATION & 0xFFFEu)) {
        return PDFS_E_DEVICE;
    }
    dev->ready = 1;
    return 0;
}

int pdfs_ina219_read(pdfs_ina219_t *dev, pdfs_ina219_raw_t *out)
{
    int rc;
    uint16_t bus = 0, cur = 0, pwr = 0;
    if ((rc = read_reg(dev, INA219_REG_BUS, &bus)) != 0) {
        return rc;
    }
    if ((rc = read_reg(dev, INA219_REG_CURRENT, &cur)) != 0) {
        return rc;
    }
    if ((rc = read_reg(dev, INA219_REG_POWER, &pwr)) != 0) {
        return rc;
    }
    /* bus register: bits 15:3 = voltage at 4 mV/LSB, bit 1 CNVR, bit 0 OVF (8.6.3.2) */
    out->bus_mv = (uint16_t)((bus >> 3) * 4u);
    out->overflow = (uint8_t)(bus & 1u);
    out->current_0p1ma = (int16_t)cur; /* current LSB = 0.1 mA */
    const uint32_t mw = (uint32_t)pwr * PDFS_INA219_POWER_LSB_MW;
    out->power_mw = (uint16_t)(mw > 0xFFFFu ? 0xFFFFu : mw);
    if (cur == 0u && pwr == 0u && bus != 0u) {
        /* current and power stay 0 while the calibration register is 0 (after a reset of
         * the device): detect it instead of reporting zero power forever */
        uint16_t cal = 0;
        if ((rc = read_reg(dev, INA219_REG_CALIBRATION, &cal)) != 0) {
            return rc;
        }
        if (cal == 0u) {
            dev->ready = 0;
            return PDFS_E_DEVICE;
        }
    }
    return 0;
}
