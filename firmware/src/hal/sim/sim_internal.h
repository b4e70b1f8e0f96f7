/*
 * Simulation HAL internals shared by its files, and the test-only hooks the unit tests use
 * beyond sim_api.h (fault injection the emulator does not need).
 *
 * The units depend one way: sim_clock.c (the clock) <- sim_uart.c, sim_i2c.c, sim_flash.c,
 * emul_*.c (the peripherals and device models) <- sim_hal.c (the scheduler: timers, main
 * loop, boot and resets, the sim_api.h seam). No unit calls into one to its right.
 */
#ifndef PDFS_SIM_INTERNAL_H
#define PDFS_SIM_INTERNAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pdfs/sim_api.h"
#include "sim_clock.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- device models on the simulated I2C bus (Zephyr emul style) ---- */
typedef struct sim_i2c_dev {
    uint8_t addr;
    int fault; /* enum pdfs_sim_fault */
    /* register pointer write + data bytes; returns false to NACK a data byte */
    bool (*write)(struct sim_i2c_dev *d, const uint8_t *w, size_t n);
    void (*read)(struct sim_i2c_dev *d, uint8_t *r, size_t n);
    void (*reset)(struct sim_i2c_dev *d); /* power-on state */
    uint32_t transfers;
} sim_i2c_dev_t;

typedef struct {
    sim_i2c_dev_t bus;
    uint8_t regs[128];
    uint8_t ptr;
    float accel_ms2[3], gyro_rad_s[3], temp_c;
    uint8_t nack_reg;  /* test hook: NACK a read starting at this register (0 = none) */
    bool nack_reg_on;
} emul_mpu6050_t;

typedef struct {
    sim_i2c_dev_t bus;
    uint16_t regs[6];
    uint8_t ptr;
    float bus_v, current_a, shunt_ohm;
} emul_ina219_t;

void emul_mpu6050_setup(emul_mpu6050_t *m, uint8_t addr);
void emul_ina219_setup(emul_ina219_t *m, uint8_t addr);
/* registers as the firmware's reads would see them now (for the tests) */
uint16_t emul_ina219_reg(emul_ina219_t *m, uint8_t reg);

extern emul_mpu6050_t g_sim_mpu;
extern emul_ina219_t g_sim_ina;

/* ---- virtual time: sim_clock.h ---- */

/* ---- flash ---- */
int sim_flash_open(const char *path); /* 0 or negative */
void sim_flash_close(void);

/* ---- UART (sim_uart.c) ---- */
void sim_uart_reset_board_side(void); /* the board's rings and shifters (at reset) */
void sim_uart_reset_all(void);        /* also the line FIFOs (at pdfs_sim_init) */
uint64_t sim_uart_next_event_ns(void); /* UINT64_MAX when idle */
void sim_uart_run_until(uint64_t now_ns);
uint64_t sim_uart_byte_ns(void);

/* ---- test-only hooks (not in sim_api.h) ---- */
/* Fail the next n flash program operations (verify mismatch) or erases. */
void pdfs_sim_flash_fail_next(int program_ops, int erase_ops);
/* NACK reads of one IMU register (Zephyr emul habit: force -EIO on a chosen register). */
void pdfs_sim_imu_nack_register(uint8_t reg, bool on);
/* Main loop period of the simulated CPU (default 100 us). */
void pdfs_sim_set_loop_period_us(uint32_t us);
/* Servo frames started since pdfs_sim_init (follows servo_rate_hz). */
uint32_t pdfs_sim_servo_frame_count(void);
/* Count of bytes the host line dropped because pdfs_sim_uart_tx was not read. */
uint32_t pdfs_sim_uart_tx_overflow(void);
/* Bytes the firmware's RX ring lost (same as hal_uart_rx_lost). */
uint32_t pdfs_sim_uart_rx_lost(void);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_SIM_INTERNAL_H */
