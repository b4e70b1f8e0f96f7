/*
 * The firmware's simulation seam: what the hardware-in-the-loop emulator (host/pdfs_host/
 * emulator) calls, through ctypes, on the firmware built for the host with the simulation
 * HAL (`pio run -e emulator` -> libpdfs_fw.so). See docs/contracts.md section 10.
 *
 * Virtual time advances only through pdfs_sim_advance_us(): inside it the firmware's own
 * timer interrupts (1 kHz CPG tick, 100 Hz sampling, servo frames), its main loop, its real
 * MPU-6050 / INA219 drivers (talking to register-level device models over the sim I2C HAL),
 * its UART (modelled at the baud rate with finite FIFOs) and its watchdog run as on the board.
 */
#ifndef PDFS_SIM_API_H
#define PDFS_SIM_API_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_SIM_API_VERSION 2 /* 2: pdfs_sim_fault */

enum pdfs_sim_device { PDFS_SIM_DEV_IMU = 0, PDFS_SIM_DEV_POWER = 1 };
enum pdfs_sim_fault {
    PDFS_SIM_FAULT_NONE = 0,  /* device answers normally */
    PDFS_SIM_FAULT_NACK = 1,  /* device NACKs its address (unplugged) */
    PDFS_SIM_FAULT_HANG = 2,  /* device holds the bus: every wait runs into its timeout */
};

int pdfs_sim_api_version(void);

/* Power-on. flash_path: file that backs the board's flash policy sector (created if absent,
 * persists across emulator runs); NULL = volatile. seed: for the sim HAL's own noise, if any.
 * Returns 0 or a negative error. */
int pdfs_sim_init(const char *flash_path, uint32_t seed);

/* Board reset (fault injection or REBOOT): RAM state is lost, the flash file is kept, the
 * firmware boots again and reports `reason` (protocol.md reset reasons) in its next INFO. */
void pdfs_sim_reset(int reason);

/* A CPU fault as the board's handlers treat it (hal_fault.c): a record (exception 3
 * HardFault .. 6 UsageFault, the faulting pc) kept across the reset that follows; the
 * firmware boots with reset reason 6 (fault) and reports the record (FAULT event, HEALTH). */
void pdfs_sim_fault(int exception, uint32_t pc);

/* Advance virtual time by us microseconds, running the firmware as the board would. */
void pdfs_sim_advance_us(uint32_t us);
uint64_t pdfs_sim_time_us(void);

/* UART. rx: bytes from the host enter the line; they reach the firmware's RX interrupt at the
 * baud rate; returns how many were accepted (the line FIFO is finite: the emulator retries).
 * tx: bytes that have left the board's TX pin by now (paced at the baud rate), up to max. */
size_t pdfs_sim_uart_rx(const uint8_t *buf, size_t n);
size_t pdfs_sim_uart_tx(uint8_t *buf, size_t max);
uint32_t pdfs_sim_uart_baud(void);

/* Servo outputs: current pulse widths in microseconds (0 = output disabled). */
void pdfs_sim_servo_us(uint16_t out[3]);

/* Physical values the device models serve through their registers. IMU: specific force
 * (m/s^2) and angular rate (rad/s) in the sensor frame, temperature (C). Power sensor: bus
 * voltage (V) and current (A) through the shunt. */
void pdfs_sim_set_imu(const float specific_force[3], const float gyro[3], float temp_c);
void pdfs_sim_set_power(float bus_v, float current_a);

/* Fault injection on the I2C devices (enum pdfs_sim_device, enum pdfs_sim_fault). */
void pdfs_sim_fault_device(int device, int fault);

/* Stall the main loop for ms of virtual time (interrupts keep running): the watchdog must
 * reset the board. */
void pdfs_sim_stall_ms(uint32_t ms);

/* Observability for tests: count of resets by cause since pdfs_sim_init. */
uint32_t pdfs_sim_reset_count(int reason);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_SIM_API_H */
