/*
 * CPG cpg_v1 (docs/contracts.md section 3): three phase oscillators (integrated-phase Hopf
 * form, Ijspeert 2007 / farms_network) with critically damped second-order convergence of
 * frequency nu, amplitude r and bias b; joint 0 is the head (lead). float32, 1 ms steps.
 * Pure computation: no HAL, no time source; the caller steps it from the 1 kHz tick.
 */
#ifndef PDFS_CPG_H
#define PDFS_CPG_H

#include <stdbool.h>
#include <stdint.h>

#include "pdfs/act_v1.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_CPG_JOINTS 3
#define PDFS_CPG_DT 0.001f
#define PDFS_CPG_GAIN_DEFAULT 20.0f     /* a, 1/s */
#define PDFS_CPG_STOP_GAIN_DEFAULT 40.0f /* a_stop for r and b during a stop, 1/s */
#define PDFS_CPG_COUPLING_DEFAULT 4.0f  /* W, 1/s */
#define PDFS_CPG_LAG 1.04719755f        /* pi/3: each joint lags the one ahead by this */
#define PDFS_CPG_REST_EPS 1e-3f

/* Enforced on every gait, whatever its source (act_v1 ranges, pdfs/act_v1.h). */
#define PDFS_GAIT_F_MIN PDFS_ACT_V1_F_MIN
#define PDFS_GAIT_F_MAX PDFS_ACT_V1_F_MAX
#define PDFS_GAIT_A_MIN_DEG PDFS_ACT_V1_A_MIN_DEG
#define PDFS_GAIT_A_MAX_DEG PDFS_ACT_V1_A_MAX_DEG
#define PDFS_GAIT_B_MAX_DEG PDFS_ACT_V1_B_MAX_DEG

typedef struct {
    float freq_hz; /* F */
    float amp_rad; /* A, peak joint amplitude */
    float bias_rad; /* B, added to every joint */
} pdfs_gait_t;

typedef struct {
    float nu, nu_dot, r, r_dot, b, b_dot; /* state */
    float phi[PDFS_CPG_JOINTS];
    float tgt_nu, tgt_r, tgt_b;           /* targets */
    pdfs_gait_t pending;                  /* queued gait (cycle-locked) */
    bool has_pending;
    bool stopping;                        /* r and b use a_stop */
    float a, a_stop, w;                   /* gains */
} pdfs_cpg_t;

/* At rest: nu = r = b = 0 and all rates 0, targets 0, phases -i pi/3. */
void pdfs_cpg_init(pdfs_cpg_t *c, float gain, float stop_gain, float coupling);
/* Change gains (parameters cpg_gain, cpg_coupling); the state is kept. */
void pdfs_cpg_set_gains(pdfs_cpg_t *c, float gain, float stop_gain, float coupling);

/* Clamp a gait into the act_v1 ranges; returns true if anything was clamped (NaN counts
 * and becomes the range's lower bound / 0 bias). */
bool pdfs_gait_clamp(pdfs_gait_t *g);

/* Queue a gait: it becomes the target at the next lead wrap, or at once when the CPG is
 * at rest (R = 0, r < 1e-3, |r_dot| < 1e-3). A later queue replaces an earlier one.
 * The gait is clamped first; returns true if it was. */
bool pdfs_cpg_queue(pdfs_cpg_t *c, pdfs_gait_t g);
/* Make a gait the target now (a decision made at a wrap, or a host action inside its
 * window): no step in angle or angular velocity, the second-order filters take it from
 * the current state. Clears any queued gait. Returns true if the gait was clamped. */
bool pdfs_cpg_apply(pdfs_cpg_t *c, pdfs_gait_t g);
/* Stop: R = 0, B = 0 at once (never cycle-locked), nu kept; r and b converge with a_stop.
 * Drops a queued gait. */
void pdfs_cpg_stop(pdfs_cpg_t *c);

/* true when the target amplitude is 0 and r, r_dot are below 1e-3. */
bool pdfs_cpg_at_rest(const pdfs_cpg_t *c);

/* One 1 ms step in the order of cpg_v1. Returns true if the lead oscillator wrapped in
 * this step (a queued gait then became the target). */
bool pdfs_cpg_step(pdfs_cpg_t *c);

/* theta_i = b + r sin(phi_i), radians (before the servo layer's joint limit). */
void pdfs_cpg_angles(const pdfs_cpg_t *c, float theta[PDFS_CPG_JOINTS]);

/* sin for the CPG's phase range: |error| < 1e-6 for |x| <= 8 pi; cheaper than libm sinf on a
 * Cortex-M4F (no argument reduction beyond a single fold). Exposed for the tests. */
float pdfs_cpg_sin(float x);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_CPG_H */
