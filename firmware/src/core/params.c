/* Parameter table (docs/protocol.md, "Parameters"). */
#include "pdfs/params.h"

#include <math.h>

typedef struct {
    float def, min, max;
    uint8_t integer; /* rounded to an integer when set */
} param_def_t;

static const param_def_t k_defs[PDFS_PARAM_COUNT + 1] = {
    [0] = {0.0f, 0.0f, 0.0f, 0},
    [PDFS_PARAM_SERVO_RATE_HZ] = {200.0f, 50.0f, 333.0f, 1},
    [2] = {1500.0f, 1000.0f, 2000.0f, 0},
    [3] = {1500.0f, 1000.0f, 2000.0f, 0},
    [4] = {1500.0f, 1000.0f, 2000.0f, 0},
    [5] = {10.3f, -20.0f, 20.0f, 0},
    [6] = {10.3f, -20.0f, 20.0f, 0},
    [7] = {10.3f, -20.0f, 20.0f, 0},
    [8] = {1000.0f, 500.0f, 2500.0f, 0},
    [9] = {1000.0f, 500.0f, 2500.0f, 0},
    [10] = {1000.0f, 500.0f, 2500.0f, 0},
    [11] = {2000.0f, 500.0f, 2500.0f, 0},
    [12] = {2000.0f, 500.0f, 2500.0f, 0},
    [13] = {2000.0f, 500.0f, 2500.0f, 0},
    [PDFS_PARAM_JOINT_LIMIT_DEG] = {45.0f, 5.0f, 60.0f, 0},
    [PDFS_PARAM_HOST_TIMEOUT_MS] = {1000.0f, 200.0f, 5000.0f, 1},
    [PDFS_PARAM_FIX_STALE_MS] = {500.0f, 100.0f, 5000.0f, 1},
    [PDFS_PARAM_HOST_ACTION_WINDOW_MS] = {100.0f, 0.0f, 500.0f, 1},
    [PDFS_PARAM_CPG_COUPLING] = {4.0f, 0.0f, 20.0f, 0},
    [PDFS_PARAM_CPG_GAIN] = {20.0f, 5.0f, 50.0f, 0},
};

void pdfs_params_defaults(pdfs_params_t *p)
{
    p->value[0] = 0.0f;
    for (int id = 1; id <= PDFS_PARAM_COUNT; id++) {
        p->value[id] = k_defs[id].def;
    }
}

int pdfs_params_range(int id, float *min, float *max)
{
    if (id < 1 || id > PDFS_PARAM_COUNT) {
        return PDFS_E_UNKNOWN_PARAM;
    }
    *min = k_defs[id].min;
    *max = k_defs[id].max;
    return 0;
}

int pdfs_params_get(const pdfs_params_t *p, int id, float *value)
{
    if (id < 1 || id > PDFS_PARAM_COUNT) {
        return PDFS_E_UNKNOWN_PARAM;
    }
    *value = p->value[id];
    return 0;
}

int pdfs_params_set(pdfs_params_t *p, int id, float value)
{
    if (id < 1 || id > PDFS_PARAM_COUNT) {
        return PDFS_E_UNKNOWN_PARAM;
    }
    const param_def_t *d = &k_defs[id];
    if (!isfinite(value) || value < d->min || value > d->max) {
        return PDFS_E_RANGE; /* NaN fails isfinite */
    }
    if (d->integer) {
        value = roundf(value);
    }
    if (id >= PDFS_PARAM_SERVO_US_PER_DEG0 && id < PDFS_PARAM_SERVO_US_PER_DEG0 + 3 &&
        fabsf(value) < 5.0f) {
        return PDFS_E_RANGE;
    }
    if (id >= PDFS_PARAM_SERVO_MIN_US0 && id < PDFS_PARAM_SERVO_MIN_US0 + 3 &&
        !(value < p->value[id + 3])) {
        return PDFS_E_RANGE; /* min must stay below max */
    }
    if (id >= PDFS_PARAM_SERVO_MAX_US0 && id < PDFS_PARAM_SERVO_MAX_US0 + 3 &&
        !(p->value[id - 3] < value)) {
        return PDFS_E_RANGE;
    }
    p->value[id] = value;
    return 0;
}
