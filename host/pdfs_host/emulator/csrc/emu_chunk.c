/* emu_chunk.c: one lockstep chunk of the emulator (lockstep.py steps 2-5) in one C call.
 *
 * The host side of the hardware-in-the-loop seam, never part of the firmware: it holds no
 * model of its own, it calls the two C libraries that already exist through function
 * pointers the Python side looks up in them (ctypes), so that neither library learns of the
 * other and the firmware core stays as it is:
 *
 *   - the plant's one-fish step, `plant_step1` of plant_step.so (plant/pdfs_plant/csrc), on
 *     the plant's own context and NumPy arrays (cstep.CLink);
 *   - the firmware's simulation seam, `pdfs_sim_*` of the loaded copy of libpdfs_fw.so
 *     (firmware/include/pdfs/sim_api.h).
 *
 * Between them, formula by formula in the Python coupling's operation order, so that the
 * two agree bitwise (-ffp-contract=off, no fast-math: each double operation is one IEEE
 * operation in source order; the only libm calls, sqrt and pow(x, 2), are correctly rounded
 * both here and in CPython):
 *
 *   - the servos (devices.py Servo.command): pulse -> angle, held on an invalid pulse;
 *   - the plant's setpoint limits (engine.py _Engine.step_one): joint limit, slew limit;
 *   - the IMU model (pdfs_plant/sensors.py ImuModel.measure, plant_coupling.py read_imu):
 *     the truth from the plant's sensors (+g on z), a new sample every `imu_every` chunks
 *     (bias walk, white noise, saturation), the same error riding on the truth in between;
 *     the standard normals are the ImuModel's own NumPy generator's, drawn in blocks by the
 *     Python side (the same stream in the same order: one seeding path), see EMU_ENEED_Z;
 *   - the mount is the identity (the contract's axes; another mount runs the Python path);
 *   - the power sensor (plant_coupling.py step/power, power.py PowerModel.bus_one): the
 *     chunk's mean electrical power from the energy difference, then the battery.
 *
 * No heap: the caller owns the context and every buffer.
 */

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#define EMU_CHUNK_ABI 2
#define EMU_ENEED_Z (-1000)   /* an IMU sample is due and the normals are used up: refill, call again */

typedef int (*plant_step1_fn)(const void *ctx, int i, int64_t nsteps, double s0, double s1, double s2);
typedef void (*servo_us_fn)(uint16_t out[3]);
typedef void (*set_imu_fn)(const float sf[3], const float w[3], float temp_c);
typedef void (*set_power_fn)(float bus_v, float current_a);
typedef size_t (*uart_rx_fn)(const uint8_t *buf, size_t n);
typedef void (*advance_fn)(uint32_t us);
typedef size_t (*uart_tx_fn)(uint8_t *buf, size_t max);

typedef struct {
    /* bound functions and the plant's context */
    const void *plant_ctx;
    plant_step1_fn plant_step1;
    servo_us_fn servo_us;
    set_imu_fn set_imu;
    set_power_fn set_power;
    uart_rx_fn uart_rx;
    advance_fn advance;
    uart_tx_fn uart_tx;
    /* the plant's arrays, fish 0 (engine.py: sens (n, nsens), energy (n,), ctrl (n, 3),
     * state (n, nstate), steps (n,)) */
    const double *sens;
    const double *energy;
    const double *ctrl;
    const double *state;
    const int64_t *steps;
    int64_t nsteps;          /* plant steps per chunk */
    int64_t chunk_us;
    double dt, joint_limit, slew_dt;   /* slew_dt: servo_slew_rad_s * dt; has_slew 0: none */
    int64_t has_slew;
    /* servos (devices.py Servo) */
    double center_us[3], us_per_deg[3], accept_min_us[3], accept_max_us[3], angle_rad[3];
    /* IMU model (sensors.py ImuModel) and its state */
    double accel_bias[3], gyro_bias[3], err_sf[3], err_w[3];
    double accel_walk, gyro_walk, accel_sigma, gyro_sigma, accel_range, gyro_range, temp_c, g;
    int64_t imu_every, imu_calls;
    const double *z;         /* standard normals of the ImuModel's generator, z[z_pos..z_len) unused */
    int64_t z_len, z_pos;
    /* power (plant_coupling.py, power.py PowerModel) */
    double energy_prev, mean_power, v_oc, r_bat;
    /* the board's TX bytes of the chunk */
    uint8_t *tx_buf;
    int64_t tx_cap, tx_len;
    /* what the chunk gave the firmware (for tests and status) */
    double setpoints[3];
    float imu_sf[3], imu_w[3], bus_v, current_a;
    /* emu_chunks: why the last run stopped (0: all done, EMU_ENEED_Z, a plant error) */
    int64_t status;
} emu_ctx;

/* emu_chunks' record of each chunk: where its TX bytes end in tx_buf, the RX bytes taken so
 * far, and the plant's truth at its end (steps, x, y, yaw unwrapped, q1..q3, energy) */
enum { REC_TX_END, REC_RX_TAKEN, REC_STEPS, REC_X, REC_Y, REC_YAW, REC_Q1, REC_Q2, REC_Q3, REC_ENERGY, REC_N };
long emu_rec_len(void) { return REC_N; }

int emu_chunk_abi(void) { return EMU_CHUNK_ABI; }
long emu_ctx_size(void) { return (long)sizeof(emu_ctx); }

static double deg2rad(double deg) {
    static const double DEG_TO_RAD = 3.14159265358979323846 / 180.0; /* CPython math.radians */
    return deg * DEG_TO_RAD;
}

/* np.maximum / np.minimum with a finite bound: a NaN input stays NaN */
static double clamp_np(double x, double range) {
    double lo = -range;
    x = x < lo ? lo : x;
    return x > range ? range : x;
}

/* Python's max(x, lo) then min(., hi) (engine.py step_one): the first argument wins ties */
static double clamp_py(double x, double lo, double hi) {
    double m = lo > x ? lo : x;
    return hi < m ? hi : m;
}

/* One IMU sample: ImuModel.measure's draws in its order (accel walk, gyro walk, accel
 * noise, gyro noise; NumPy's normal(0, s) is 0 + s * standard_normal). */
static void imu_measure(emu_ctx *c, const double sf[3], const double w[3], double msf[3], double mw[3]) {
    const double *z = c->z + c->z_pos;
    int k = 0;
    if (c->accel_walk != 0.0) {
        for (int j = 0; j < 3; j++) c->accel_bias[j] = c->accel_bias[j] + (0.0 + c->accel_walk * z[k++]);
    }
    if (c->gyro_walk != 0.0) {
        for (int j = 0; j < 3; j++) c->gyro_bias[j] = c->gyro_bias[j] + (0.0 + c->gyro_walk * z[k++]);
    }
    for (int j = 0; j < 3; j++) msf[j] = clamp_np(sf[j] + c->accel_bias[j] + (0.0 + c->accel_sigma * z[k++]), c->accel_range);
    for (int j = 0; j < 3; j++) mw[j] = clamp_np(w[j] + c->gyro_bias[j] + (0.0 + c->gyro_sigma * z[k++]), c->gyro_range);
    c->z_pos += k;
}

static int64_t normals_per_sample(const emu_ctx *c) {
    return 6 + (c->accel_walk != 0.0 ? 3 : 0) + (c->gyro_walk != 0.0 ? 3 : 0);
}

/* One chunk: servos -> plant (nsteps) -> IMU and power to the firmware -> the host's bytes
 * offered to the RX line (rx NULL: none, or the link is stalled) -> the firmware advances
 * chunk_us -> its TX bytes into tx_buf (tx_len; a full buffer leaves the rest in the sim
 * UART for the caller to drain). Returns the RX bytes the line took (>= 0), EMU_ENEED_Z
 * before doing anything when normals are needed, or the plant's negative error. */
static int64_t chunk1(emu_ctx *c, const uint8_t *rx, int64_t rx_len) {
    int draw = c->imu_calls % c->imu_every == 0;
    if (draw && c->z_len - c->z_pos < normals_per_sample(c)) return EMU_ENEED_Z;

    uint16_t pulses[3];
    c->servo_us(pulses);
    double sp[3];
    for (int j = 0; j < 3; j++) {
        double p = (double)pulses[j];
        if (pulses[j] && c->accept_min_us[j] <= p && p <= c->accept_max_us[j])
            c->angle_rad[j] = deg2rad((p - c->center_us[j]) / c->us_per_deg[j]);
        c->setpoints[j] = c->angle_rad[j];
        sp[j] = clamp_py(c->angle_rad[j], -c->joint_limit, c->joint_limit);
    }
    if (c->has_slew) {
        double dq = c->slew_dt * (double)c->nsteps;
        for (int j = 0; j < 3; j++) sp[j] = c->ctrl[j] + clamp_py(sp[j] - c->ctrl[j], -dq, dq);
    }
    int rc = c->plant_step1(c->plant_ctx, 0, c->nsteps, sp[0], sp[1], sp[2]);
    if (rc) return rc;
    double e = c->energy[0];
    c->mean_power = (e - c->energy_prev) / ((double)c->nsteps * c->dt);
    c->energy_prev = e;

    /* IMU: plant imu_truth (sens[6:9] + g on z, sens[9:12]) -> ImuModel -> identity mount */
    double sf[3] = {c->sens[6], c->sens[7], c->sens[8] + c->g}, w[3] = {c->sens[9], c->sens[10], c->sens[11]};
    double msf[3], mw[3];
    if (draw) {
        imu_measure(c, sf, w, msf, mw);
        for (int j = 0; j < 3; j++) {
            c->err_sf[j] = msf[j] - sf[j];
            c->err_w[j] = mw[j] - w[j];
        }
    } else {
        for (int j = 0; j < 3; j++) {
            msf[j] = clamp_np(sf[j] + c->err_sf[j], c->accel_range);
            mw[j] = clamp_np(w[j] + c->err_w[j], c->gyro_range);
        }
    }
    c->imu_calls++;
    for (int j = 0; j < 3; j++) {
        c->imu_sf[j] = (float)msf[j];
        c->imu_w[j] = (float)mw[j];
    }
    c->set_imu(c->imu_sf, c->imu_w, (float)c->temp_c);

    /* power: PowerModel.bus_one of the chunk's mean power */
    double v, a;
    if (c->r_bat <= 0.0) {
        v = c->v_oc;
        a = c->mean_power / c->v_oc;
    } else {
        double q = pow(c->v_oc, 2.0) - 4.0 * c->r_bat * c->mean_power;
        double disc = sqrt(0.0 > q ? 0.0 : q);
        a = (c->v_oc - disc) / (2.0 * c->r_bat);
        v = c->v_oc - a * c->r_bat;
    }
    c->bus_v = (float)v;
    c->current_a = (float)a;
    c->set_power(c->bus_v, c->current_a);

    int64_t taken = 0;
    if (rx != NULL && rx_len > 0) taken = (int64_t)c->uart_rx(rx, (size_t)rx_len);

    c->advance((uint32_t)c->chunk_us);

    /* FirmwareLib.uart_tx: read until the UART gives less than asked (appended at tx_len) */
    for (;;) {
        int64_t room = c->tx_cap - c->tx_len;
        if (room <= 0) break;
        int64_t n = (int64_t)c->uart_tx(c->tx_buf + c->tx_len, (size_t)room);
        c->tx_len += n;
        if (n < room) break;
    }
    return taken;
}

/* One chunk, its TX bytes alone in tx_buf. */
int64_t emu_chunk(emu_ctx *c, const uint8_t *rx, int64_t rx_len) {
    c->tx_len = 0;
    return chunk1(c, rx, rx_len);
}

/* Up to n chunks in a row (the lockstep's bursts, while nothing needs Python between chunks):
 * the host's bytes rx[0..rx_len) are offered chunk after chunk as the lockstep offers them
 * (what the line did not take yet, rx NULL: none), the TX bytes collect in tx_buf from 0,
 * rec gets REC_N doubles per chunk. Stops early (status EMU_ENEED_Z or the plant's error)
 * before a chunk that cannot run, or when tx_buf has less than 4 KiB left. Returns the
 * chunks done. */
int64_t emu_chunks(emu_ctx *c, const uint8_t *rx, int64_t rx_len, int64_t n, double *rec) {
    int64_t taken = 0, k = 0;
    c->tx_len = 0;
    c->status = 0;
    for (; k < n; k++) {
        if (c->tx_cap - c->tx_len < 4096) break;
        int64_t left = rx_len - taken;
        int64_t got = chunk1(c, left > 0 ? rx + taken : NULL, left > 0 ? left : 0);
        if (got < 0) {
            c->status = got;
            break;
        }
        taken += got;
        double *r = rec + REC_N * k;
        r[REC_TX_END] = (double)c->tx_len;
        r[REC_RX_TAKEN] = (double)taken;
        r[REC_STEPS] = (double)c->steps[0];
        for (int j = 0; j < 6; j++) r[REC_X + j] = c->state[1 + j];
        r[REC_ENERGY] = c->energy[0];
    }
    return k;
}
