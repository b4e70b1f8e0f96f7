/*
 * MPU-6050 and INA219 drivers against the simulation HAL's register-level device models:
 * configuration (wake, ranges, DLPF, calibration) read back, scaling of what the models
 * serve, and every failure (wrong WHO_AM_I, NACK, a bus-holding device, a NACKed
 * register, a device reset behind the driver's back) returned as an error within the
 * transfer's deadline.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>

#include <cmocka.h>

#include "hal/hal.h"
#include "hal/sim/sim_internal.h"
#include "pdfs/ina219.h"
#include "pdfs/mpu6050.h"

static int setup(void **state)
{
    (void)state;
    emul_mpu6050_setup(&g_sim_mpu, PDFS_MPU6050_ADDR);
    emul_ina219_setup(&g_sim_ina, PDFS_INA219_ADDR);
    pdfs_sim_imu_nack_register(0, false);
    return 0;
}

static void test_mpu_init_configures(void **state)
{
    (void)state;
    pdfs_mpu6050_t dev;
    assert_int_equal(g_sim_mpu.regs[MPU6050_REG_PWR_MGMT_1], 0x40); /* asleep at power-on */
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), 0);
    assert_true(dev.ready);
    assert_int_equal(g_sim_mpu.regs[MPU6050_REG_PWR_MGMT_1], 0x01); /* awake, PLL X */
    assert_int_equal(g_sim_mpu.regs[MPU6050_REG_SMPLRT_DIV], 9);
    assert_int_equal(g_sim_mpu.regs[MPU6050_REG_CONFIG], 3);
    assert_int_equal(g_sim_mpu.regs[MPU6050_REG_GYRO_CONFIG], 0x08);  /* +-500 dps */
    assert_int_equal(g_sim_mpu.regs[MPU6050_REG_ACCEL_CONFIG], 0x08); /* +-4 g */
}

static void test_mpu_burst_read_scaling(void **state)
{
    (void)state;
    pdfs_mpu6050_t dev;
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), 0);
    const float f[3] = {1.0f, -2.0f, 9.80665f};
    const float w[3] = {0.1f, -0.2f, 0.5f};
    pdfs_sim_set_imu(f, w, 36.53f + 10.0f);
    const uint32_t before = g_sim_mpu.bus.transfers;
    pdfs_mpu6050_raw_t raw;
    assert_int_equal(pdfs_mpu6050_read(&dev, &raw), 0);
    assert_int_equal(g_sim_mpu.bus.transfers - before, 1); /* one 14-byte burst */
    assert_int_equal(raw.accel[2], 8192);
    assert_int_equal(raw.accel[0], (int)lrintf(1.0f / 9.80665f * 8192.0f));
    assert_int_equal(raw.accel[1], (int)lrintf(-2.0f / 9.80665f * 8192.0f));
    assert_int_equal(raw.gyro[2], (int)lrintf(0.5f * 57.2957795f * 65.5f));
    assert_int_equal(raw.gyro[1], (int)lrintf(-0.2f * 57.2957795f * 65.5f));
    assert_int_equal(raw.temp, 3400);
    /* saturation at the range (+-4 g) */
    const float big[3] = {100.0f, -100.0f, 0.0f};
    pdfs_sim_set_imu(big, w, 25.0f);
    assert_int_equal(pdfs_mpu6050_read(&dev, &raw), 0);
    assert_int_equal(raw.accel[0], 32767);
    assert_int_equal(raw.accel[1], -32768);
}

static void test_mpu_wrong_identity(void **state)
{
    (void)state;
    g_sim_mpu.regs[MPU6050_REG_WHO_AM_I] = 0x70; /* e.g. an MPU-6500 answering */
    pdfs_mpu6050_t dev;
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), PDFS_E_DEVICE);
    assert_false(dev.ready);
}

static void test_mpu_nack_and_hang_bounded(void **state)
{
    (void)state;
    pdfs_mpu6050_t dev;
    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_NACK);
    uint64_t t0 = sim_clock_now_ns();
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), PDFS_E_NACK);
    assert_true(sim_clock_now_ns() - t0 < 100000u); /* an address NACK costs one byte time */
    assert_true(dev.errors >= 1u);

    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_HANG);
    t0 = sim_clock_now_ns();
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), PDFS_E_TIMEOUT);
    assert_int_equal(sim_clock_now_ns() - t0, (uint64_t)HAL_I2C_TIMEOUT_US * 1000u); /* one deadline */

    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_NONE);
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), 0);
    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_HANG);
    pdfs_mpu6050_raw_t raw;
    t0 = sim_clock_now_ns();
    assert_int_equal(pdfs_mpu6050_read(&dev, &raw), PDFS_E_TIMEOUT);
    assert_true(sim_clock_now_ns() - t0 <= (uint64_t)HAL_I2C_TIMEOUT_US * 1000u);
    pdfs_sim_fault_device(PDFS_SIM_DEV_IMU, PDFS_SIM_FAULT_NONE);
}

static void test_mpu_register_nack(void **state)
{
    (void)state;
    pdfs_mpu6050_t dev;
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), 0);
    pdfs_sim_imu_nack_register(MPU6050_REG_ACCEL_XOUT_H, true);
    pdfs_mpu6050_raw_t raw;
    assert_int_equal(pdfs_mpu6050_read(&dev, &raw), PDFS_E_NACK);
    pdfs_sim_imu_nack_register(MPU6050_REG_ACCEL_XOUT_H, false);
    assert_int_equal(pdfs_mpu6050_read(&dev, &raw), 0);
}

static void test_mpu_asleep_holds_data(void **state)
{
    (void)state;
    pdfs_mpu6050_t dev;
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), 0);
    const float f[3] = {0.0f, 0.0f, 9.80665f}, w[3] = {0.0f, 0.0f, 0.0f};
    pdfs_sim_set_imu(f, w, 25.0f);
    pdfs_mpu6050_raw_t raw;
    assert_int_equal(pdfs_mpu6050_read(&dev, &raw), 0);
    /* the device resets (power glitch): asleep, data frozen; the driver's init wakes it */
    g_sim_mpu.bus.reset(&g_sim_mpu.bus);
    const float f2[3] = {0.0f, 0.0f, -9.80665f};
    pdfs_sim_set_imu(f2, w, 25.0f);
    assert_int_equal(pdfs_mpu6050_read(&dev, &raw), 0);
    assert_int_equal(raw.accel[2], 0); /* reset values, not updated while asleep */
    assert_int_equal(pdfs_mpu6050_init(&dev, PDFS_MPU6050_ADDR), 0);
    assert_int_equal(pdfs_mpu6050_read(&dev, &raw), 0);
    assert_int_equal(raw.accel[2], -8192);
}

static void test_ina_init_and_values(void **state)
{
    (void)state;
    pdfs_ina219_t dev;
    assert_int_equal(g_sim_ina.regs[INA219_REG_CONFIG], INA219_CONFIG_DEFAULT);
    assert_int_equal(pdfs_ina219_init(&dev, PDFS_INA219_ADDR), 0);
    assert_int_equal(g_sim_ina.regs[INA219_REG_CONFIG], PDFS_INA219_CONFIG);
    assert_int_equal(g_sim_ina.regs[INA219_REG_CALIBRATION], PDFS_INA219_CALIBRATION);
    pdfs_sim_set_power(7.4f, 1.25f);
    pdfs_ina219_raw_t p;
    assert_int_equal(pdfs_ina219_read(&dev, &p), 0);
    assert_int_equal(p.bus_mv, 7400);
    assert_int_equal(p.current_0p1ma, 12500);
    assert_int_equal(p.power_mw, 9250); /* 12500 * 1850 / 5000 = 4625 LSB of 2 mW */
    assert_int_equal(p.overflow, 0);
    pdfs_sim_set_power(6.0f, -0.5f); /* regeneration: negative current */
    assert_int_equal(pdfs_ina219_read(&dev, &p), 0);
    assert_int_equal(p.current_0p1ma, -5000);
    assert_int_equal(p.power_mw, 3000);
    pdfs_sim_set_power(7.4f, 4.0f); /* 400 mV across the shunt: beyond +-320 mV */
    assert_int_equal(pdfs_ina219_read(&dev, &p), 0);
    assert_int_equal(p.overflow, 1);
    assert_int_equal(p.current_0p1ma, 32000);
}

static void test_ina_failures(void **state)
{
    (void)state;
    pdfs_ina219_t dev;
    assert_int_equal(pdfs_ina219_init(&dev, PDFS_INA219_ADDR), 0);
    pdfs_sim_set_power(7.4f, 1.0f);
    /* reset behind our back: calibration 0 -> current and power read 0 -> detected */
    g_sim_ina.bus.reset(&g_sim_ina.bus);
    pdfs_ina219_raw_t p;
    assert_int_equal(pdfs_ina219_read(&dev, &p), PDFS_E_DEVICE);
    assert_false(dev.ready);
    assert_int_equal(pdfs_ina219_init(&dev, PDFS_INA219_ADDR), 0);
    assert_int_equal(pdfs_ina219_read(&dev, &p), 0);
    assert_int_equal(p.current_0p1ma, 10000);

    pdfs_sim_fault_device(PDFS_SIM_DEV_POWER, PDFS_SIM_FAULT_NACK);
    assert_int_equal(pdfs_ina219_read(&dev, &p), PDFS_E_NACK);
    assert_int_equal(pdfs_ina219_init(&dev, PDFS_INA219_ADDR), PDFS_E_NACK);
    pdfs_sim_fault_device(PDFS_SIM_DEV_POWER, PDFS_SIM_FAULT_HANG);
    const uint64_t t0 = sim_clock_now_ns();
    assert_int_equal(pdfs_ina219_read(&dev, &p), PDFS_E_TIMEOUT);
    /* the first failed transfer ends the read: one deadline, not three */
    assert_int_equal(sim_clock_now_ns() - t0, (uint64_t)HAL_I2C_TIMEOUT_US * 1000u);
    pdfs_sim_fault_device(PDFS_SIM_DEV_POWER, PDFS_SIM_FAULT_NONE);
    /* a config that does not read back (a different device at 0x40) */
    assert_int_equal(pdfs_ina219_init(&dev, PDFS_INA219_ADDR), 0);
}

static void test_i2c_contract(void **state)
{
    (void)state;
    uint8_t b = 0;
    assert_int_equal(hal_i2c_write_read(0x55, &b, 1, &b, 1, 1000), PDFS_E_NACK); /* nobody */
    assert_int_equal(hal_i2c_write_read(0x68, NULL, 1, NULL, 0, 1000), PDFS_E_ARG);
    assert_int_equal(hal_i2c_write_read(0x68, NULL, 0, NULL, 0, 1000), PDFS_E_ARG);
    /* a transfer longer than its deadline fails at the deadline */
    uint8_t buf[14];
    const uint8_t reg = 0x3B;
    assert_int_equal(hal_i2c_write_read(0x68, &reg, 1, buf, 14, 100), PDFS_E_TIMEOUT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_mpu_init_configures, setup),
        cmocka_unit_test_setup(test_mpu_burst_read_scaling, setup),
        cmocka_unit_test_setup(test_mpu_wrong_identity, setup),
        cmocka_unit_test_setup(test_mpu_nack_and_hang_bounded, setup),
        cmocka_unit_test_setup(test_mpu_register_nack, setup),
        cmocka_unit_test_setup(test_mpu_asleep_holds_data, setup),
        cmocka_unit_test_setup(test_ina_init_and_values, setup),
        cmocka_unit_test_setup(test_ina_failures, setup),
        cmocka_unit_test_setup(test_i2c_contract, setup),
    };
    return cmocka_run_group_tests_name("drivers", tests, NULL, NULL);
}
