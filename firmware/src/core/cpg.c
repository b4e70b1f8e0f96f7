/* CPG cpg_v1 (docs/contracts.md section 3); see pdfs/cpg.h. */
#include "pdfs/cpg.h"

#include <math.h>
#include <string.h>

#define TWO_PI 6.28318530718f
#define PI_F 3.14159265359f
#define DEG2RAD 0.0174532925199f

void pdfs_cpg_set_gains(pdfs_cpg_t *c, float gain, float stop_gain, float coupling)
{
    c->a = gain;
    c->a_stop = stop_gain;
    c->w = coupling;
}

void pdfs_cpg_init(pdfs_cpg_t *c, float gain, float stop_gain, float coupling)
{
    memset(c, 0, sizeof *c);
    for (int i = 0; i < PDFS_CPG_JOINTS; i++) {
        c->phi[i] = -(float)i * PDFS_CPG_LAG;
    }
    pdfs_cpg_set_gains(c, gain, stop_gain, coupling);
}

static float clampf(float x, float lo, float hi, bool *clamped)
{
    if (!(x >= lo)) { /* also NaN */
        *clamped = true;
        return lo;
    }
    if (x > hi) {
        *clamped = true;
        return hi;
    }
    return x;
}

bool pdfs_gait_clamp(pdfs_gait_t *g)
{
    bool clamped = false;
    g->freq_hz = clampf(g->freq_hz, PDFS_GAIT_F_MIN, PDFS_GAIT_F_MAX, &clamped);
    g->amp_rad = clampf(g->amp_rad, PDFS_GAIT_A_MIN_DEG * DEG2RAD, PDFS_GAIT_A_MAX_DEG * DEG2RAD,
                        &clamped);
    if (isnan(g->bias_rad)) {
        g->bias_rad = 0.0f;
        clamped = true;
    }
    g->bias_rad = clampf(g->bias_rad, -PDFS_GAIT_B_MAX_DEG * DEG2RAD,
                         PDFS_GAIT_B_MAX_DEG * DEG2RAD, &clamped);
    return clamped;
}

bool pdfs_cpg_at_rest(const pdfs_cpg_t *c)
{
    return c->tgt_r == 0.0f && c->r < PDFS_CPG_REST_EPS && fabsf(c->r_dot) < PDFS_CPG_REST_EPS;
}

static void set_target(pdfs_cpg_t *c, const pdfs_gait_t *g)
{
    c->tgt_nu = g->freq_hz;
    c->tgt_r = g->amp_rad;
    c->tgt_b = g->bias_rad;
    c->stopping = false;
}

bool pdfs_cpg_apply(pdfs_cpg_t *c, pdfs_gait_t g)
{
    const bool clamped = pdfs_gait_clamp(&g);
    set_target(c, &g);
    c->has_pending = false;
    return clamped;
}

bool pdfs_cpg_queue(pdfs_cpg_t *c, pdfs_gait_t g)
{
    const bool clamped = pdfs_gait_clamp(&g);
    if (pdfs_cpg_at_rest(c)) {
        set_target(c, &g);
        c->has_pending = false;
    } else {
        c->pending = g;
        c->has_pending = true;
    }
    return clamped;
}

void pdfs_cpg_stop(pdfs_cpg_t *c)
{
    c->tgt_r = 0.0f;
    c->tgt_b = 0.0f;
    c->stopping = true;
    c->has_pending = false;
}

/* x'' = a (a/4 (X - x) - x'), semi-implicit Euler */
static inline void converge(float *x, float *xdot, float target, float a)
{
    *xdot += PDFS_CPG_DT * a * (0.25f * a * (target - *x) - *xdot);
    *x += PDFS_CPG_DT * *xdot;
}

bool pdfs_cpg_step(pdfs_cpg_t *c)
{
    const float a_rb = c->stopping ? c->a_stop : c->a;
    converge(&c->nu, &c->nu_dot, c->tgt_nu, c->a);
    converge(&c->r, &c->r_dot, c->tgt_r, a_rb);
    converge(&c->b, &c->b_dot, c->tgt_b, a_rb);

    /* phases, Jacobi: all from the old phases. dphi_i = 2 pi nu + sum W sin(phi_j - phi_i -
     * psi_ij), psi_{i,i-1} = +pi/3 (joint i lags joint i-1), psi_{i-1,i} = -pi/3. */
    const float w = c->w;
    const float base = TWO_PI * c->nu;
    const float d01 = pdfs_cpg_sin(c->phi[1] - c->phi[0] + PDFS_CPG_LAG); /* j=1 on i=0 */
    const float d10 = pdfs_cpg_sin(c->phi[0] - c->phi[1] - PDFS_CPG_LAG); /* j=0 on i=1 */
    const float d12 = pdfs_cpg_sin(c->phi[2] - c->phi[1] + PDFS_CPG_LAG); /* j=2 on i=1 */
    const float d21 = pdfs_cpg_sin(c->phi[1] - c->phi[2] - PDFS_CPG_LAG); /* j=1 on i=2 */
    c->phi[0] += PDFS_CPG_DT * (base + w * d01);
    c->phi[1] += PDFS_CPG_DT * (base + w * (d10 + d12));
    c->phi[2] += PDFS_CPG_DT * (base + w * d21);

    if (c->phi[0] >= TWO_PI) {
        for (int i = 0; i < PDFS_CPG_JOINTS; i++) {
            c->phi[i] -= TWO_PI;
        }
        if (c->has_pending) {
            set_target(c, &c->pending);
            c->has_pending = false;
        }
        return true;
    }
    return false;
}

float pdfs_cpg_sin(float x)
{
    /* fold into [-pi, pi] with one rounding, then into [-pi/2, pi/2], then an odd
     * minimax-style polynomial (Taylor to x^11, error < 6e-8 on [-pi/2, pi/2]). */
    const float k = floorf(x * (1.0f / TWO_PI) + 0.5f);
    x -= k * TWO_PI;
    if (x > 0.5f * PI_F) {
        x = PI_F - x;
    } else if (x < -0.5f * PI_F) {
        x = -PI_F - x;
    }
    const float x2 = x * x;
    return x * (1.0f + x2 * (-1.6666667e-1f +
                       x2 * (8.3333333e-3f + x2 * (-1.9841270e-4f +
                                                  x2 * (2.7557319e-6f + x2 * -2.5052108e-8f)))));
}

void pdfs_cpg_angles(const pdfs_cpg_t *c, float theta[PDFS_CPG_JOINTS])
{
    for (int i = 0; i < PDFS_CPG_JOINTS; i++) {
        theta[i] = c->b + c->r * pdfs_cpg_sin(c->phi[i]);
    }
}
