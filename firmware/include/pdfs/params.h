/*
 * Run-time parameters (docs/protocol.md, "Parameters"): a table of ids with defaults and
 * ranges, checked on every set. Values live in RAM (defaults at every boot).
 */
#ifndef PDFS_PARAMS_H
#define PDFS_PARAMS_H

#include <stdint.h>

#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

enum {
    PDFS_PARAM_SERVO_RATE_HZ = 1,
    PDFS_PARAM_SERVO_CENTER_US0 = 2,  /* 2..4 */
    PDFS_PARAM_SERVO_US_PER_DEG0 = 5, /* 5..7 */
    PDFS_PARAM_SERVO_MIN_US0 = 8,     /* 8..10 */
    PDFS_PARAM_SERVO_MAX_US0 = 11,    /* 11..13 */
    PDFS_PARAM_JOINT_LIMIT_DEG = 14,
    PDFS_PARAM_HOST_TIMEOUT_MS = 15,
    PDFS_PARAM_FIX_STALE_MS = 16,
    PDFS_PARAM_HOST_ACTION_WINDOW_MS = 17,
    PDFS_PARAM_CPG_COUPLING = 18,
    PDFS_PARAM_CPG_GAIN = 19,
    PDFS_PARAM_COUNT = 19,
};

typedef struct {
    float value[PDFS_PARAM_COUNT + 1]; /* indexed by id; [0] unused */
} pdfs_params_t;

void pdfs_params_defaults(pdfs_params_t *p);

/* Value of a known id (no check: callers use the enum). */
static inline float pdfs_params_value(const pdfs_params_t *p, int id) { return p->value[id]; }

/* Range of an id: 0, or PDFS_E_UNKNOWN_PARAM. */
PDFS_MUST_CHECK int pdfs_params_range(int id, float *min, float *max);
/* Current value: 0, or PDFS_E_UNKNOWN_PARAM. */
PDFS_MUST_CHECK int pdfs_params_get(const pdfs_params_t *p, int id, float *value);
/* Set with every check (range, NaN, |us_per_deg| >= 5, servo min < max): 0 and the value
 * now in force (integer parameters are rounded to the nearest integer), or
 * PDFS_E_UNKNOWN_PARAM / PDFS_E_RANGE with nothing changed. */
PDFS_MUST_CHECK int pdfs_params_set(pdfs_params_t *p, int id, float value);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_PARAMS_H */
