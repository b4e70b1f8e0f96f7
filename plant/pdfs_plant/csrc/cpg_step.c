/* cpg_v1 in double, many 1 ms steps per call: the C form of pdfs_plant/cpg.py's `Cpg._step`,
 * for the plant's cycle runner (training/pdfs_train/envs/plant_runner.py), which otherwise
 * spends more time stepping the CPG in NumPy, one millisecond per call, than MuJoCo spends on
 * the physics.
 *
 * Each double operation is the one cpg.py does, in its order (built with -ffp-contract=off, no
 * fast-math: no FMA contraction, no reassociation); sin() is the C library's where cpg.py's is
 * NumPy's, so the two agree to float rounding, not bit for bit
 * (tests/plant/test_cpg_advance.py). The fish are independent: each is stepped on its own.
 *
 * State layout (row-major, n fish): x, xd, phi, targets, queued: double[n][3] (x = nu, r, b);
 * has_queued, stopping: uint8_t[n].
 *
 * cpg_advance(n, ...): every fish i with active[i] != 0 takes steps until it has taken limit[i]
 * or a step wraps its lead phase (phi_0 >= 2 pi; that step counts). took[i] is the number of
 * steps taken, wrapped[i] 1 when the last one wrapped. Fish with active[i] == 0 keep their
 * state (took 0, wrapped 0). A wrap subtracts 2 pi from the three phases and, when a gait is
 * queued, makes it the target (stopping and has_queued cleared): cpg.py's step 3.
 */
#include <math.h>
#include <stdint.h>

#define CPG_ABI 1

int cpg_abi(void) { return CPG_ABI; }

typedef struct {
    double a, a_stop, w, dt, lag, two_pi;
} cpg_consts;

long cpg_consts_size(void) { return (long)sizeof(cpg_consts); }

static int step_one(const cpg_consts *c, double *x, double *xd, double *phi, double *tgt,
                    const double *queued, uint8_t *has_queued, uint8_t *stopping) {
    const double dt = c->dt;
    for (int k = 0; k < 3; k++) {
        double a = (*stopping && k > 0) ? c->a_stop : c->a;
        /* xd += dt * a * (0.25 * a * (tgt - x) - xd) */
        xd[k] += (dt * a) * ((0.25 * a) * (tgt[k] - x[k]) - xd[k]);
    }
    for (int k = 0; k < 3; k++)
        x[k] += dt * xd[k];
    const double base = c->two_pi * x[0];
    const double w = c->w;
    const double d01 = sin(phi[1] - phi[0] + c->lag);
    const double d10 = sin(phi[0] - phi[1] - c->lag);
    const double d12 = sin(phi[2] - phi[1] + c->lag);
    const double d21 = sin(phi[1] - phi[2] - c->lag);
    phi[0] += dt * (base + w * d01);
    phi[1] += dt * (base + w * (d10 + d12));
    phi[2] += dt * (base + w * d21);
    if (!(phi[0] >= c->two_pi))
        return 0;
    for (int k = 0; k < 3; k++)
        phi[k] -= c->two_pi;
    if (*has_queued) {
        for (int k = 0; k < 3; k++)
            tgt[k] = queued[k];
        *stopping = 0;
        *has_queued = 0;
    }
    return 1;
}

void cpg_advance(const cpg_consts *c, int n, const uint8_t *active, const int64_t *limit,
                 double *x, double *xd, double *phi, double *targets, const double *queued,
                 uint8_t *has_queued, uint8_t *stopping, int64_t *took, uint8_t *wrapped) {
    for (int i = 0; i < n; i++) {
        took[i] = 0;
        wrapped[i] = 0;
        if (!active[i])
            continue;
        for (int64_t s = 0; s < limit[i]; s++) {
            int wr = step_one(c, x + 3 * i, xd + 3 * i, phi + 3 * i, targets + 3 * i, queued + 3 * i,
                              has_queued + i, stopping + i);
            took[i]++;
            if (wr) {
                wrapped[i] = 1;
                break;
            }
        }
    }
}
