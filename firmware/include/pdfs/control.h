/*
 * The device's control core: trial state machine, cycle-locked decisions (onboard policy,
 * host, open loop), the CPG and servo outputs, 100 Hz sampling of the IMU and power sensor,
 * and the failsafes (docs/protocol.md "Failsafes", docs/contracts.md 3-5).
 *
 * Contexts (app.c wires them to the HAL):
 *   pdfs_ctl_tick_1ms()      1 kHz timer interrupt: CPG step, decisions at the lead wrap,
 *                            horizon / host-timeout / loop-stall checks.
 *   pdfs_ctl_servo_frame()   servo frame interrupt: angles -> joint limit -> pulses.
 *   pdfs_ctl_sample_100hz()  10 ms timer interrupt: sensor reads (I2C with deadlines),
 *                            sensor health, obs accumulators, one telemetry sample.
 *   everything else          main loop (commands, sending); takes critical sections where
 *                            it touches state the interrupts use.
 * Times are board microseconds (hal_time_us), passed in so the logic is testable.
 */
#ifndef PDFS_CONTROL_H
#define PDFS_CONTROL_H

#include <stdbool.h>
#include <stdint.h>

#include "pdfs/cpg.h"
#include "pdfs/ina219.h"
#include "pdfs/link.h"
#include "pdfs/mpu6050.h"
#include "pdfs/obs.h"
#include "pdfs/params.h"
#include "pdfs/policy_store.h"
#include "pdfs/proto.h"
#include "pdfs/servo.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef PDFS_EVENT_QUEUE
#define PDFS_EVENT_QUEUE 16u
#endif
#ifndef PDFS_SAMPLE_QUEUE
#define PDFS_SAMPLE_QUEUE 4u
#endif
#ifndef PDFS_CYCLE_QUEUE
#define PDFS_CYCLE_QUEUE 2u
#endif
#define PDFS_SENSOR_FAULT_AFTER 3u    /* consecutive failed samples before a fault */
#define PDFS_SENSOR_RETRY_SAMPLES 100u /* re-initialise a faulted sensor every 1 s */
#define PDFS_LOOP_STALL_MS 250u       /* main loop silent this long: ramp the gait down */
#define PDFS_TELEMETRY_HZ 100u

typedef struct {
    volatile uint8_t head, tail; /* head: next write, tail: next read */
} pdfs_ctl_ring_idx_t;

typedef struct {
    pdfs_mpu6050_t dev;
    pdfs_ina219_t pdev;
    uint8_t fails;    /* consecutive failed samples */
    bool fault;
    uint16_t retry_in; /* samples until the next re-initialisation attempt */
} pdfs_ctl_sensor_health_t;

typedef struct {
    /* configuration */
    pdfs_params_t params;
    pdfs_servo_cal_t cal;
    uint8_t reset_reason;
    /* outputs */
    pdfs_cpg_t cpg;
    pdfs_servo_out_t servo;
    /* trial */
    uint8_t state;
    uint8_t mode;
    uint32_t t_start_us;
    uint32_t horizon_us;
    pdfs_gait_t open_loop_gait;
    uint16_t cycle;
    float action[3];        /* action in force (policy units, [-1, 1]) */
    bool stale;             /* STALE_FIX at the last decision */
    bool host_timeout_flag; /* sticky until the next trial start */
    uint8_t last_end; /* the last trial's end reason + 1 (flags END), 0: none since start/boot */
    bool clamped;           /* a computed value was clamped since the last telemetry frame */
    /* host mode */
    uint32_t t_wrap_us;     /* time of the last decision */
    bool host_acted;        /* the host's action for this cycle arrived in its window */
    bool host_pending;      /* a late action waits for the next wrap */
    float host_pending_action[3];
    /* failsafe */
    uint32_t t_host_rx_us;
    volatile uint32_t ms_since_poll;
    bool stall_stopped;
    /* observation */
    pdfs_obs_t obs;
    /* sensors */
    pdfs_ctl_sensor_health_t imu, pwr;
    pdfs_mpu6050_raw_t imu_last;
    pdfs_ina219_raw_t pwr_last;
    uint32_t tel_seq;
    /* policy */
    pdfs_policy_store_t policy;
    /* interrupt -> main queues */
    pdfs_msg_event_t events[PDFS_EVENT_QUEUE];
    pdfs_ctl_ring_idx_t ev_idx;
    uint32_t events_lost;
    pdfs_msg_telemetry_t samples[PDFS_SAMPLE_QUEUE];
    pdfs_ctl_ring_idx_t smp_idx;
    uint32_t samples_lost;
    pdfs_msg_cycle_t cycles[PDFS_CYCLE_QUEUE];
    pdfs_ctl_ring_idx_t cyc_idx;
    uint32_t cycles_lost;
} pdfs_ctl_t;

/* Boot: parameters to defaults, CPG at rest, sensors initialised (a sensor that does not
 * answer starts faulted and is retried every second), policy from flash or compiled in,
 * BOOT and POLICY_ACTIVE events queued. */
void pdfs_ctl_init(pdfs_ctl_t *c, uint8_t reset_reason, uint32_t now_us);

/* interrupt handlers */
void pdfs_ctl_tick_1ms(pdfs_ctl_t *c, uint32_t now_us);
void pdfs_ctl_servo_frame(pdfs_ctl_t *c, uint16_t pulse_us[3]);
void pdfs_ctl_sample_100hz(pdfs_ctl_t *c, uint32_t now_us);

/* main loop: called once per iteration (resets the loop-stall guard) */
void pdfs_ctl_poll(pdfs_ctl_t *c, uint32_t now_us);
/* Send what the interrupts queued (events, CYCLE, TELEMETRY) through the link. */
void pdfs_ctl_flush(pdfs_ctl_t *c, pdfs_link_t *link);

/* commands (main loop); each returns 0 or a negative pdfs_err_t, *detail the field index
 * for PDFS_E_RANGE. */
void pdfs_ctl_host_seen(pdfs_ctl_t *c, uint32_t now_us);
PDFS_MUST_CHECK int pdfs_ctl_set_gait(pdfs_ctl_t *c, const pdfs_msg_gait_t *g, uint16_t *detail);
PDFS_MUST_CHECK int pdfs_ctl_set_action(pdfs_ctl_t *c, const pdfs_msg_set_action_t *a,
                                        uint32_t now_us, uint16_t *detail);
PDFS_MUST_CHECK int pdfs_ctl_start_trial(pdfs_ctl_t *c, const pdfs_msg_start_trial_t *m,
                                         uint32_t now_us, uint16_t *detail);
void pdfs_ctl_stop(pdfs_ctl_t *c, uint32_t now_us);
void pdfs_ctl_pos_fix(pdfs_ctl_t *c, const pdfs_msg_pos_fix_t *m, uint32_t now_us);
PDFS_MUST_CHECK int pdfs_ctl_param_set(pdfs_ctl_t *c, uint16_t id, float value);
bool pdfs_ctl_in_trial(const pdfs_ctl_t *c);

/* state for replies */
uint16_t pdfs_ctl_flags(const pdfs_ctl_t *c);
void pdfs_ctl_fill_info(const pdfs_ctl_t *c, pdfs_msg_info_t *info, uint32_t now_us);
/* queue an event from the main loop or an interrupt */
void pdfs_ctl_event(pdfs_ctl_t *c, uint8_t code, int32_t value, uint32_t now_us);

/* act_v1 mapping without a policy (host mode, open-loop reporting). */
void pdfs_ctl_action_to_gait(const float a[3], pdfs_gait_t *g);
void pdfs_ctl_gait_to_action(const pdfs_gait_t *g, float a[3]);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_CONTROL_H */
