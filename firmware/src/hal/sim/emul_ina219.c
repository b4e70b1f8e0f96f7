/*
 * Register-level INA219 model (TI SBOS448G), serving what core/ina219.c reads and writes,
 * from the bus voltage and current the plant sets (pdfs_sim_set_power).
 *
 * Modelled: CONFIG (0x00) resets to 0x399F, bit 15 RST restores the reset values; PGA
 * (bits 12:11) limits the shunt voltage to 40/80/160/320 mV; BRNG (bit 13) 16 / 32 V;
 * SHUNT (0x01) = Vshunt / 10 uV (two's complement); BUS (0x02) = (Vbus / 4 mV) << 3 with
 * CNVR (bit 1) set and OVF (bit 0) when the shunt saturates; CURRENT (0x04) =
 * SHUNT * CAL / 4096 and POWER (0x03) = |CURRENT| * (BUS >> 3) / 5000 (datasheet 8.5.1),
 * both 0 while CALIBRATION (0x05) is 0; CALIBRATION bit 0 reads 0. Registers are
 * big-endian 16-bit; writes take a pointer byte and two data bytes; reads use the last
 * pointer. Shunt resistor 0.1 ohm.
 */
#include <math.h>
#include <string.h>

#include "sim_internal.h"

emul_ina219_t g_sim_ina;

static void ina_reset(sim_i2c_dev_t *d)
{
    emul_ina219_t *m = (emul_ina219_t *)d;
    memset(m->regs, 0, sizeof m->regs);
    m->regs[0] = 0x399Fu;
    m->ptr = 0;
}

static int32_t clamp32(int32_t x, int32_t lo, int32_t hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

uint16_t emul_ina219_reg(emul_ina219_t *m, uint8_t reg)
{
    const uint16_t cfg = m->regs[0];
    const int32_t pga_lim = 4000 << ((cfg >> 11) & 3u); /* 40 mV = 4000 LSB, doubling */
    const float vsh = m->current_a * m->shunt_ohm;
    int32_t shunt = (int32_t)lrintf(vsh / 10e-6f);
    const bool ovf = shunt > pga_lim || shunt < -pga_lim;
    shunt = clamp32(shunt, -pga_lim, pga_lim);
    const float vmax = (cfg & 0x2000u) ? 32.0f : 16.0f;
    float vb = m->bus_v < 0.0f ? 0.0f : (m->bus_v > vmax ? vmax : m->bus_v);
    const int32_t bus = (int32_t)lrintf(vb / 0.004f);
    const uint16_t cal = m->regs[5];
    const int32_t cur = clamp32((int32_t)(((int64_t)shunt * cal) / 4096), -32768, 32767);
    const int32_t pwr =
        clamp32((int32_t)(((int64_t)(cur < 0 ? -cur : cur) * bus) / 5000), 0, 65535);
    switch (reg) {
    case 0x00:
        return cfg;
    case 0x01:
        return (uint16_t)(int16_t)shunt;
    case 0x02:
        return (uint16_t)((bus << 3) | 0x2 | (ovf ? 1 : 0));
    case 0x03:
        return cal ? (uint16_t)pwr : 0u;
    case 0x04:
        return cal ? (uint16_t)(int16_t)cur : 0u;
    case 0x05:
        return cal;
    default:
        return 0;
    }
}

static bool ina_write(sim_i2c_dev_t *d, const uint8_t *w, size_t n)
{
    emul_ina219_t *m = (emul_ina219_t *)d;
    m->ptr = w[0];
    if (n >= 3u) {
        const uint16_t v = (uint16_t)(((uint16_t)w[1] << 8) | w[2]);
        if (m->ptr == 0x00u) {
            if (v & 0x8000u) {
                ina_reset(d);
            } else {
                m->regs[0] = v;
            }
        } else if (m->ptr == 0x05u) {
            m->regs[5] = (uint16_t)(v & 0xFFFEu);
        }
        /* 0x01..0x04 are read-only: the device acknowledges and ignores */
    }
    return m->ptr <= 0x05u; /* pointer to a register that does not exist: NACK */
}

static void ina_read(sim_i2c_dev_t *d, uint8_t *r, size_t n)
{
    emul_ina219_t *m = (emul_ina219_t *)d;
    const uint16_t v = emul_ina219_reg(m, m->ptr);
    for (size_t i = 0; i < n; i++) {
        r[i] = (i % 2u == 0u) ? (uint8_t)(v >> 8) : (uint8_t)v;
    }
}

void emul_ina219_setup(emul_ina219_t *m, uint8_t addr)
{
    memset(m, 0, sizeof *m);
    m->bus.addr = addr;
    m->bus.write = ina_write;
    m->bus.read = ina_read;
    m->bus.reset = ina_reset;
    m->shunt_ohm = 0.1f;
    m->bus_v = 7.4f; /* a 2S battery at rest until the plant says otherwise */
    m->current_a = 0.0f;
    ina_reset(&m->bus);
}
