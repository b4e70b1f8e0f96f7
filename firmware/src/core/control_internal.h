/*
 * Private to the control core (control.c and its ctl_*.c rooms): what they share and nothing
 * outside needs. The public interface is pdfs/control.h.
 *
 *   control.c       init, the trial state machine (decisions, the 1 kHz tick, failsafes),
 *                   the servo frame, the state flags
 *   ctl_gait.c      act_v1 and the policy's action map, gait messages and their ranges
 *   ctl_queue.c     the event / CYCLE / sample queues the interrupts fill and the main loop
 *                   sends (pdfs_ctl_event, pdfs_ctl_flush)
 *   ctl_sensors.c   sensor start-up, the 100 Hz sample, sensor health and its failsafe
 *   ctl_commands.c  the host commands' effects (SET_GAIT .. PARAM_SET) and INFO's fields
 */
#ifndef PDFS_CONTROL_INTERNAL_H
#define PDFS_CONTROL_INTERNAL_H

#include <math.h>
#include <stdbool.h>
#include <stdint.h>

#include "pdfs/control.h"

#define DEG2RAD 0.0174532925199f
#define RAD2DEG 57.2957795131f
#define GYRO_RAD_PER_LSB (DEG2RAD / 65.5f) /* +-500 dps range */

/* ctl_gait.c */
void ctl_policy_action_to_gait(const pdfs_ctl_t *c, const float a[3], pdfs_gait_t *g);
void ctl_gait_from_msg(const pdfs_msg_gait_t *m, pdfs_gait_t *g);
int ctl_check_gait(const pdfs_msg_gait_t *m, uint16_t *detail, uint16_t first_field);

/* ctl_sensors.c */
void ctl_sensor_init_imu(pdfs_ctl_t *c);
void ctl_sensor_init_pwr(pdfs_ctl_t *c);

/* ctl_queue.c */
void ctl_push_cycle(pdfs_ctl_t *c, uint32_t now_us, uint8_t decided_by, const float *obs);

/* control.c */
void ctl_apply_params(pdfs_ctl_t *c);
void ctl_end_trial(pdfs_ctl_t *c, int reason, uint32_t now_us);
void ctl_failsafe_stop(pdfs_ctl_t *c, int reason, uint32_t now_us);
void ctl_decide(pdfs_ctl_t *c, uint32_t now_us, bool at_start);

/* round to nearest and saturate to [lo, hi]; NaN goes to lo */
static inline int32_t ctl_round_sat(float x, int32_t lo, int32_t hi)
{
    if (!(x >= (float)lo)) {
        return lo;
    }
    if (x >= (float)hi) {
        return hi;
    }
    return (int32_t)lroundf(x);
}

/* ring helpers: one producer context at a time (interrupt pushes run with interrupts
 * masked at their own priority; main-loop pushes take a critical section) */
static inline bool ctl_ring_push_slot(pdfs_ctl_ring_idx_t *r, uint8_t cap, uint8_t *slot)
{
    const uint8_t next = (uint8_t)((r->head + 1u) % cap);
    if (next == r->tail) {
        return false;
    }
    *slot = r->head;
    return true;
}

static inline void ctl_ring_commit(pdfs_ctl_ring_idx_t *r, uint8_t cap)
{
    r->head = (uint8_t)((r->head + 1u) % cap);
}

static inline bool ctl_ring_pop_slot(const pdfs_ctl_ring_idx_t *r, uint8_t *slot)
{
    if (r->tail == r->head) {
        return false;
    }
    *slot = r->tail;
    return true;
}

static inline void ctl_ring_release(pdfs_ctl_ring_idx_t *r, uint8_t cap)
{
    r->tail = (uint8_t)((r->tail + 1u) % cap);
}

#endif /* PDFS_CONTROL_INTERNAL_H */
