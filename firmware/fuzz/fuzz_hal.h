/*
 * The fuzz HAL (fuzz_hal.c): hal.h for the command-handler fuzz target, in which virtual time
 * costs nothing unless the harness asks for it (docs/firmware.md, Fuzzing).
 *
 *  - Host bytes go straight into the board's RX ring (fz_rx): no line time. The main loop runs
 *    whenever the ring is full and once after the bytes, so nothing is lost unless the harness
 *    asks for a burst (then a full ring loses bytes, counted as an overrun, as on the board).
 *  - The clock moves only in fz_advance_ms(): per millisecond the 1 kHz tick (with the watchdog
 *    check), the servo frames due, the 10 ms sample and one main-loop iteration, in the sim
 *    HAL's order. I2C transfers take no time.
 *  - TX keeps the board's 512-byte ring (whole frames or nothing, E_NOSPACE when full); it
 *    drains at the baud rate: 11.52 bytes per millisecond advanced, and one byte per host byte
 *    received (full duplex at one baud rate), to fz_tx_sink().
 *  - The sensors are the sim HAL's register-level device models (emul_mpu6050.c,
 *    emul_ina219.c, sim_i2c.c). The flash sector is RAM with flash semantics, erased at power-on.
 *  - fz_snapshot_save() after a power-on and fz_snapshot_restore() before each input give the
 *    state that power-on gave (the firmware's RAM: g_pdfs_app and the upload buffer, this HAL's
 *    state, the device models, the flash sector).
 */
#ifndef PDFS_FUZZ_HAL_H
#define PDFS_FUZZ_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* Power-on: erased flash, fresh device models, firmware RAM zeroed, pdfs_app_init(). */
void fz_power_on(void);
/* A reset of the board (hal_reset_reason_t; a fault reason becomes a pin reset, as
 * pdfs_sim_reset does): the firmware boots again, flash and device models kept. */
void fz_reset(int reason);

void fz_snapshot_save(void);
void fz_snapshot_restore(void);
/* Byte-equal to the saved snapshot (the check that a restore gives a power-on's state). */
bool fz_snapshot_equal(void);

/* Host -> board: n bytes into the RX ring. burst: no main-loop iteration until all are in
 * (a full ring loses bytes). */
void fz_rx(const uint8_t *b, size_t n, bool burst);
/* One main-loop iteration (and the reset it may have asked for). */
void fz_poll(void);
/* Run ms milliseconds of virtual time. */
void fz_advance_ms(uint32_t ms);
/* Stall the main loop for the next ms milliseconds (interrupts keep running). */
void fz_stall_ms(uint32_t ms);
/* Hand every byte still in the TX ring to the sink (as if the line had all the time it needs,
 * without running the clock). */
void fz_tx_flush(void);

/* Fault injection: the IMU (device 0) or power sensor (1) answers normally (0), NACKs (1),
 * hangs the bus (2); the next program/erase operations of the flash fail. */
void fz_sensor_fault(int device, int fault);
void fz_flash_fail_next(int program_ops, int erase_ops);

uint32_t fz_time_ms(void);
uint32_t fz_rx_lost_total(void);

/* Implemented by the harness: the bytes the board's TX pin sends, the bytes the firmware
 * reads from its RX ring (hal_uart_read), in order, and every boot (pdfs_app_init about to run). */
void fz_tx_sink(const uint8_t *b, size_t n);
void fz_rx_read_hook(const uint8_t *b, size_t n);
void fz_boot_hook(int reason);

#endif /* PDFS_FUZZ_HAL_H */
