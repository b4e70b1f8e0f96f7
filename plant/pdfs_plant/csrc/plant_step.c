/* plant_step.c: the reference plant's stepping loop and explicit force model in C.
 *
 * The same model as the Python engine of plant/pdfs_plant/ (engine.py
 * `_Engine.step` and `_update_force`, wake.py `TailForce.update`, power.py
 * `PowerModel.total_power`, flow.py `FlowField.velocity`), written formula by formula
 * in the same operation order, so that the two agree to float rounding: with
 * -ffp-contract=off and no fast-math every double operation is one IEEE operation in
 * source order; only sin, cos, exp, pow and sqrt come from the C library here and from
 * Python's math module / NumPy there (the same libm for the scalar one-fish path).
 *
 * Per fish, plant_step runs the physics steps: mj_step, then from the step's sensors the
 * power (left Riemann sum of the energy), the running sums of the axial accelerations and of
 * gyro z, head u, v; every K steps of the fish's own step count the explicit forces (added
 * mass, the accelerating medium's push, surface wave drag, Lighthill's tail force with the
 * Jones/Wagner lag and the wake memory) and the medium velocity are recomputed and held.
 * Everything the Python engine keeps per fish lives in the caller's NumPy arrays (pointers in
 * plant_ctx), so both backends read out the same way and the Python one stays the oracle
 * (tests/plant/test_plant_cbackend.py).
 *
 * Threads: plant_step deals the fish round-robin to the threads of a plant_pool (POSIX
 * threads kept between calls; plant_pool_new / plant_pool_free); each fish has its own mjData
 * (and, in a flow, its own mjModel for its opt.wind), so fish never share mutable state and the
 * result does not depend on the number of threads.
 *
 * Errors (negative returns): PLANT_EGUST, a gust table too short for the times asked (the
 * caller extends it before each call).
 */

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>

#include <mujoco/mujoco.h>

#define PLANT_ABI 3
#define PLANT_EGUST (-1)
#define PLANT_MAX_THREADS 64

/* sensordata layout (model.py SENSOR_LAYOUT, checked at load) */
enum { S_ACC = 6, S_GYRO_Z = 11, S_HEAD_U = 12, S_TE_VX = 15, S_TE_VY = 16, S_ACC1 = 18, S_ACC2 = 21, S_ACC3 = 24 };
static const int VEL_X[4] = {12, 27, 30, 33};
static const int VEL_Y[4] = {13, 28, 31, 34};
/* state layout (mjSTATE_FULLPHYSICS: time, qpos x y yaw q1 q2 q3, qvel ...) */
enum { ST_X = 1, ST_YAW = 3, ST_XDOT = 7, ST_R = 9 };

static const double JONES_A0 = 0.165, JONES_A1 = 0.335; /* wake.py JONES_A */
static const double JONES_B0 = 0.0455, JONES_B1 = 0.3;  /* wake.py JONES_B */
static const double PI = 3.141592653589793;              /* math.pi */
static const double H_FLOW = 1e-3;                        /* the medium's central difference, s */
static const double JET_RAMP_FRACTION = 0.2;              /* flow.py */

/* One fish's medium velocity (flow.py FlowField for its spec and realisation). */
typedef struct {
    double inflow, lat_hz, lat_amp, lat_phase, gust_frac, gust_period;
    int32_t active;   /* 0: still water (FlowField returns zeros) */
    int32_t has_lat, has_gust, plume, njet, pad_;
    const double *gust; /* this fish's gust values g_0, g_1, ... */
    int64_t ngust;
    const double *jets; /* njet rows (t0, dur, speed, x0, width, is_plume) */
} plant_flow;

typedef struct {
    int32_t n, nstate, nsens, nbody, K, still, plume, pad_;
    double dt;
    /* power.py */
    double pw_c, pw_inv_c, pw_inv_eta_g, pw_p_idle_servo, pw_k_friction, pw_inv_eta_bec, pw_p_idle, pw_p_max;
    /* bodies head, link1..3 */
    double ma[4], mtot[4];
    int32_t body[4];
    double lever, k_wave, inv_u_hump;
    /* wake.py */
    double tf_m, tf_inv_b, tf_vmin, alpha_up, alpha_dn, loss_up, loss_dn, min_half, max_half, f_rest, arm_w;
    int32_t wagner, memory;
    /* MuJoCo, one per fish */
    mjModel **models;
    mjData **datas;
    /* the engine's per-fish arrays (rows of n) */
    double *state, *sens, *energy, *p_last, *acc_sum, *cum, *xfrc, *wind, *ctrl;
    int64_t *steps;
    double *z1, *z2, *w_prev, *t_prev, *t_cross, *f_tail, *f_wake, *eta, *armed, *has_ref;
    const plant_flow *flow;
} plant_ctx;

int plant_abi(void) { return PLANT_ABI; }

/* The constants this file keeps of the Python model's, for cstep.py to check against their
 * sources (wake.py, flow.py, model.py) at load: 7 numbers, then the 16 sensordata indices. */
int plant_constants(double *out, int n) {
    const double v[] = {JONES_A0, JONES_A1, JONES_B0, JONES_B1, PI, H_FLOW, JET_RAMP_FRACTION,
                        S_ACC, S_ACC1, S_ACC2, S_ACC3, S_GYRO_Z, S_HEAD_U, S_TE_VX, S_TE_VY,
                        VEL_X[0], VEL_X[1], VEL_X[2], VEL_X[3], VEL_Y[0], VEL_Y[1], VEL_Y[2], VEL_Y[3]};
    int k = (int)(sizeof v / sizeof v[0]);
    for (int i = 0; i < k && i < n; i++) out[i] = v[i];
    return k;
}
long plant_ctx_size(void) { return (long)sizeof(plant_ctx); }
long plant_flow_size(void) { return (long)sizeof(plant_flow); }

/* ---- flow.py ------------------------------------------------------------------------ */

static double jet_window(double t, double t0, double dur) {
    double ramp = JET_RAMP_FRACTION * dur;
    double x = t - t0;
    double w = (x >= 0 && x <= dur) ? 1.0 : 0.0;
    if (x >= 0 && x < ramp) w = 0.5 - 0.5 * cos(PI * x / ramp);
    if (x > dur - ramp && x <= dur) w = 0.5 - 0.5 * cos(PI * (dur - x) / ramp);
    return w;
}

/* FlowField.velocity for one fish at time t and tank x (used by plumes only). */
static int flow_velocity(const plant_flow *f, double t, double x, double out[2]) {
    out[0] = 0.0;
    out[1] = 0.0;
    if (!f->active) return 0;
    if (f->inflow != 0.0) {
        double speed = f->inflow;
        if (f->has_gust) {
            double kf = floor(t / f->gust_period);
            int64_t k = (int64_t)kf;
            if (k < 0 || k + 1 >= f->ngust) return PLANT_EGUST;
            double frac = t / f->gust_period - kf;
            double g0 = f->gust[k], g1 = f->gust[k + 1];
            double wgt = 0.5 - 0.5 * cos(PI * frac);
            speed = speed * (1.0 + g0 + (g1 - g0) * wgt);
        }
        out[0] = -speed;
    }
    if (f->has_lat) out[1] += f->lat_amp * sin(2.0 * PI * f->lat_hz * t + f->lat_phase);
    for (int j = 0; j < f->njet; j++) {
        const double *jt = f->jets + 6 * j;
        double v = jt[2] * jet_window(t, jt[0], jt[1]);
        if (jt[5] != 0.0) {
            double z = 2.0 * (x - jt[3]) / jt[4];
            v = v * exp(-z * z);
        }
        out[1] += v;
    }
    return 0;
}

/* ---- wake.py TailForce.update (one fish) ----------------------------------------------- */

static void tail_update(const plant_ctx *c, int i, double t, double vx, double vy, double *fx_out, double *fy_out) {
    double u = -vx;
    double w = vy;
    double dt = t - c->t_prev[i];
    double scale;
    if (c->memory) {
        double wp = c->w_prev[i];
        int crossed = (wp * w < 0.0 || (wp != 0.0 && w == 0.0)) && c->armed[i] != 0.0;
        double tcross = c->t_cross[i];
        int event = 0, ok = 0;
        double half = 0.0, tc = 0.0;
        if (crossed) {
            tc = c->t_prev[i] + (wp / (wp - w)) * dt;
            if (c->has_ref[i] == 0.0) { /* the first after rest: starts the clock */
                c->has_ref[i] = 1.0;
                c->armed[i] = 0.0;
                c->t_cross[i] = tc;
                tcross = tc;
            } else {
                half = tc - tcross;
                event = half >= c->min_half;
                ok = event;
            }
        }
        if (!event && (t - tcross > c->max_half)) {
            event = 1;
            ok = 0;
            tc = t;
            c->has_ref[i] = 0.0;
        }
        if (event) {
            double f = ok ? 0.5 / half : c->f_rest;
            if (ok) c->armed[i] = 0.0;
            double fw = c->f_wake[i];
            fw = fw + (f > fw ? c->alpha_up : c->alpha_dn) * (f - fw);
            double mu = (fw - f) / (fw + f);
            double mpos = mu > 0.0 ? mu : 0.0, mneg = -mu > 0.0 ? -mu : 0.0;
            c->eta[i] = 1.0 - c->loss_dn * mpos - c->loss_up * mneg;
            c->f_wake[i] = fw;
            c->f_tail[i] = ok ? f : 0.0;
            c->t_cross[i] = tc;
        }
        if (fabs(w) > c->arm_w) c->armed[i] = 1.0;
        scale = c->tf_m * c->eta[i];
    } else {
        scale = c->tf_m;
    }
    double fx = 0.5 * scale * w * w;
    double fy = scale * w * u;
    if (c->wagner) {
        double sp = sqrt(u * u + w * w);
        double rate = (sp > c->tf_vmin ? sp : c->tf_vmin) * c->tf_inv_b * dt;
        double k1 = 1.0 - exp(-JONES_B0 * rate);
        double k2 = 1.0 - exp(-JONES_B1 * rate);
        double *z1 = c->z1 + 2 * i, *z2 = c->z2 + 2 * i;
        double a = z1[0], b = z1[1];
        a += k1 * (fx - a);
        b += k1 * (fy - b);
        z1[0] = a;
        z1[1] = b;
        double cc = z2[0], d = z2[1];
        cc += k2 * (fx - cc);
        d += k2 * (fy - d);
        z2[0] = cc;
        z2[1] = d;
        double a0 = 1.0 - JONES_A0 - JONES_A1;
        double nfx = a0 * fx + JONES_A0 * a + JONES_A1 * cc;
        double nfy = a0 * fy + JONES_A0 * b + JONES_A1 * d;
        fx = nfx;
        fy = nfy;
    }
    c->w_prev[i] = w;
    c->t_prev[i] = t;
    *fx_out = fx;
    *fy_out = fy;
}

/* ---- engine.py _Engine._update_force ------------------------------------------------- */

static int update_force(const plant_ctx *c, int i) {
    const double *st = c->state + (size_t)i * c->nstate;
    const double *sn = c->sens + (size_t)i * c->nsens;
    const int K = c->K;
    double yaw = st[ST_YAW], q1 = st[ST_YAW + 1], q2 = st[ST_YAW + 2], q3 = st[ST_YAW + 3];
    double th[4] = {yaw, yaw + q1, yaw + q1 + q2, yaw + q1 + q2 + q3};
    double rr[4] = {st[ST_R], st[ST_R] + st[ST_R + 1], st[ST_R] + st[ST_R + 1] + st[ST_R + 2],
                    st[ST_R] + st[ST_R + 1] + st[ST_R + 2] + st[ST_R + 3]};
    double cs[4], sn4[4];
    for (int j = 0; j < 4; j++) {
        cs[j] = cos(th[j]);
        sn4[j] = sin(th[j]);
    }
    double t = (double)c->steps[i] * c->dt;
    double *wind = c->wind + 2 * i;
    double wx = wind[0], wy = wind[1];
    double *accs = c->acc_sum + 4 * i;
    double inv_k = 1.0 / K;
    double acc[4];
    for (int j = 0; j < 4; j++) {
        acc[j] = accs[j] * inv_k;
        accs[j] = 0.0;
    }
    double fx[4], fy[4], tz[4], du[2] = {0.0, 0.0};
    const plant_flow *fl = c->flow + i;
    if (!c->still) {
        double tm = t + 0.5 * K * c->dt;
        double xa = 0.0, xb = 0.0;
        if (c->plume) {
            double xd = st[ST_XDOT];
            double xm = st[ST_X] + xd * 0.5 * K * c->dt;
            xa = xm + xd * H_FLOW;
            xb = xm - xd * H_FLOW;
        }
        double va[2], vb[2];
        if (flow_velocity(fl, tm + H_FLOW, xa, va) || flow_velocity(fl, tm - H_FLOW, xb, vb)) return PLANT_EGUST;
        du[0] = (va[0] - vb[0]) / (2 * H_FLOW);
        du[1] = (va[1] - vb[1]) / (2 * H_FLOW);
    }
    for (int j = 0; j < 4; j++) {
        double cj = cs[j], sj = sn4[j];
        double u = sn[VEL_X[j]] - (cj * wx + sj * wy);
        double v = sn[VEL_Y[j]] - (-sj * wx + cj * wy);
        double fbx = c->ma[j] * (acc[j] + rr[j] * v);
        double fby = c->ma[j] * (rr[j] * u);
        fx[j] = cj * fbx - sj * fby;
        fy[j] = sj * fbx + cj * fby;
        tz[j] = -c->ma[j] * u * v;
        if (!c->still) {
            double along = du[0] * cj + du[1] * sj;
            fx[j] += c->mtot[j] * du[0] - c->ma[j] * along * cj;
            fy[j] += c->mtot[j] * du[1] - c->ma[j] * along * sj;
        }
    }
    if (c->k_wave > 0.0) {
        double u0 = sn[VEL_X[0]] - (cs[0] * wx + sn4[0] * wy);
        double r4 = pow(u0 * c->inv_u_hump, 4.0);
        double fw = -c->k_wave * r4 / (1.0 + r4) * fabs(u0) * u0;
        fx[0] += cs[0] * fw;
        fy[0] += sn4[0] * fw;
    }
    double c3 = cs[3], s3 = sn4[3];
    double vx = sn[S_TE_VX] - (c3 * wx + s3 * wy);
    double vy = sn[S_TE_VY] - (-s3 * wx + c3 * wy);
    double fxl, fyl;
    tail_update(c, i, t, vx, vy, &fxl, &fyl);
    double tfx = c3 * fxl - s3 * fyl;
    double tfy = s3 * fxl + c3 * fyl;
    fx[3] += tfx;
    fy[3] += tfy;
    tz[3] += c->lever * (c3 * tfy - s3 * tfx);
    double *xf = c->xfrc + (size_t)i * c->nbody * 6;
    for (int j = 0; j < 4; j++) {
        double *row = xf + 6 * c->body[j];
        row[0] = fx[j];
        row[1] = fy[j];
        row[5] = tz[j];
    }
    mjData *d = c->datas[i];
    for (int k = 0; k < c->nbody * 6; k++) d->xfrc_applied[k] = xf[k];
    if (!c->still) {
        double xm = c->plume ? st[ST_X] + st[ST_XDOT] * 0.5 * K * c->dt : 0.0;
        double w[2];
        if (flow_velocity(fl, t + 0.5 * K * c->dt, xm, w)) return PLANT_EGUST;
        wind[0] = w[0];
        wind[1] = w[1];
        c->models[i]->opt.wind[0] = w[0];
        c->models[i]->opt.wind[1] = w[1];
    }
    return 0;
}

/* ---- power.py PowerModel.total_power -------------------------------------------------- */

static double total_power(const plant_ctx *c, const double *r) {
    double tot = 0.0;
    for (int j = 0; j < 3; j++) {
        double F = r[j], w = r[3 + j];
        double tau = F - c->pw_c * w;
        double mech = tau * w;
        tot += ((c->pw_p_idle_servo + c->pw_k_friction * fabs(w)) + (mech > 0.0 ? mech : 0.0) * c->pw_inv_eta_g) +
               tau * tau * c->pw_inv_c;
    }
    double p = c->pw_p_idle + tot * c->pw_inv_eta_bec;
    return p < c->pw_p_max ? p : c->pw_p_max;
}

/* ---- engine.py _Engine.step -------------------------------------------------------------- */

static int step_fish(const plant_ctx *c, int i, int64_t nsteps) {
    const mjModel *m = c->models[i];
    mjData *d = c->datas[i];
    const int K = c->K;
    const double dt = c->dt;
    const double *ctrl = c->ctrl + 3 * i;
    d->ctrl[0] = ctrl[0];
    d->ctrl[1] = ctrl[1];
    d->ctrl[2] = ctrl[2];
    double *accs = c->acc_sum + 4 * i, *cum = c->cum + 3 * i;
    double *sens = c->sens + (size_t)i * c->nsens;
    while (nsteps > 0) {
        int64_t steps = c->steps[i];
        int64_t k = K - steps % K;
        if (nsteps < k) k = nsteps;
        double e = c->energy[i], pw = c->p_last[i];
        double a0 = accs[0], a1 = accs[1], a2 = accs[2], a3 = accs[3];
        double g = cum[0], uu = cum[1], vv = cum[2];
        for (int64_t j = 0; j < k; j++) {
            mj_step(m, d);
            const double *r = d->sensordata;
            pw = total_power(c, r);
            e += pw * dt;
            a0 += r[S_ACC];
            a1 += r[S_ACC1];
            a2 += r[S_ACC2];
            a3 += r[S_ACC3];
            g += r[S_GYRO_Z] * dt;
            uu += r[S_HEAD_U] * dt;
            vv += r[S_HEAD_U + 1] * dt;
        }
        c->energy[i] = e;
        c->p_last[i] = pw;
        accs[0] = a0;
        accs[1] = a1;
        accs[2] = a2;
        accs[3] = a3;
        cum[0] = g;
        cum[1] = uu;
        cum[2] = vv;
        for (int s = 0; s < c->nsens; s++) sens[s] = d->sensordata[s];
        mj_getState(m, d, c->state + (size_t)i * c->nstate, mjSTATE_FULLPHYSICS);
        steps += k;
        c->steps[i] = steps;
        nsteps -= k;
        if (steps % K == 0) {
            int rc = update_force(c, i);
            if (rc) return rc;
        }
    }
    return 0;
}

typedef struct {
    const plant_ctx *c;
    const int64_t *idx, *nsteps;
    int m, t0, stride, rc;
} job_t;

static void *run_job(void *arg) {
    job_t *j = (job_t *)arg;
    for (int r = j->t0; r < j->m; r += j->stride) {
        int rc = step_fish(j->c, (int)j->idx[r], j->nsteps[r]);
        if (rc && !j->rc) j->rc = rc;
    }
    return NULL;
}

/* A pool of worker threads kept between calls (starting threads per call would cost ~2 % of a
 * 64-fish batch). Share 0 of every call runs on the calling thread; worker t runs share t. */
struct plant_pool {
    int nthread; /* shares per call: the workers that started + the caller */
    pthread_t th[PLANT_MAX_THREADS];
    pthread_mutex_t mu, call;
    pthread_cond_t go, done;
    long gen;
    int pending, stop;
    job_t jobs[PLANT_MAX_THREADS];
};

static void *worker(void *arg) {
    struct plant_pool *p = ((void **)arg)[0];
    int t = (int)(intptr_t)((void **)arg)[1];
    free(arg);
    long seen = 0;
    for (;;) {
        pthread_mutex_lock(&p->mu);
        while (p->gen == seen && !p->stop) pthread_cond_wait(&p->go, &p->mu);
        if (p->stop) {
            pthread_mutex_unlock(&p->mu);
            return NULL;
        }
        seen = p->gen;
        pthread_mutex_unlock(&p->mu);
        run_job(&p->jobs[t]);
        pthread_mutex_lock(&p->mu);
        if (--p->pending == 0) pthread_cond_signal(&p->done);
        pthread_mutex_unlock(&p->mu);
    }
}

/* A pool for calls of up to nthread shares (nthread - 1 workers); NULL when out of memory.
 * Workers that cannot be started leave fewer shares (the same results). */
struct plant_pool *plant_pool_new(int nthread) {
    if (nthread > PLANT_MAX_THREADS) nthread = PLANT_MAX_THREADS;
    if (nthread < 1) nthread = 1;
    struct plant_pool *p = calloc(1, sizeof *p);
    if (!p) return NULL;
    pthread_mutex_init(&p->mu, NULL);
    pthread_mutex_init(&p->call, NULL);
    pthread_cond_init(&p->go, NULL);
    pthread_cond_init(&p->done, NULL);
    p->nthread = 1;
    for (int t = 1; t < nthread; t++) {
        void **arg = malloc(2 * sizeof(void *));
        if (!arg) break;
        arg[0] = p;
        arg[1] = (void *)(intptr_t)t;
        if (pthread_create(&p->th[t], NULL, worker, arg) != 0) {
            free(arg);
            break;
        }
        p->nthread = t + 1;
    }
    return p;
}

void plant_pool_free(struct plant_pool *p) {
    if (!p) return;
    pthread_mutex_lock(&p->mu);
    p->stop = 1;
    pthread_cond_broadcast(&p->go);
    pthread_mutex_unlock(&p->mu);
    for (int t = 1; t < p->nthread; t++) pthread_join(p->th[t], NULL);
    pthread_cond_destroy(&p->go);
    pthread_cond_destroy(&p->done);
    pthread_mutex_destroy(&p->mu);
    pthread_mutex_destroy(&p->call);
    free(p);
}

int plant_pool_threads(const struct plant_pool *p) { return p ? p->nthread : 1; }

/* Step fish idx[0..m) by nsteps[r] physics steps each, their setpoints held (c->ctrl rows),
 * dealt round-robin to the pool's threads (pool NULL: all on the calling thread). Returns 0,
 * or the first negative error met (the other fish still ran). Calls on one pool from several
 * threads take turns. */
int plant_step(const plant_ctx *c, int m, const int64_t *idx, const int64_t *nsteps, struct plant_pool *pool) {
    int shares = pool ? pool->nthread : 1;
    if (shares > m) shares = m;
    if (shares <= 1) {
        job_t j = {c, idx, nsteps, m, 0, 1, 0};
        run_job(&j);
        return j.rc;
    }
    pthread_mutex_lock(&pool->call);
    for (int t = 0; t < pool->nthread; t++)
        pool->jobs[t] = (job_t){c, idx, nsteps, t < shares ? m : 0, t, shares, 0};
    pthread_mutex_lock(&pool->mu);
    pool->pending = pool->nthread - 1;
    pool->gen++;
    pthread_cond_broadcast(&pool->go);
    pthread_mutex_unlock(&pool->mu);
    run_job(&pool->jobs[0]);
    pthread_mutex_lock(&pool->mu);
    while (pool->pending > 0) pthread_cond_wait(&pool->done, &pool->mu);
    pthread_mutex_unlock(&pool->mu);
    int rc = 0;
    for (int t = 0; t < shares && !rc; t++) rc = pool->jobs[t].rc;
    pthread_mutex_unlock(&pool->call);
    return rc;
}

/* One fish i by nsteps steps at setpoints (s0, s1, s2), written into its ctrl row first: the
 * one-fish path (FishPlant), one call with plain arguments. */
int plant_step1(const plant_ctx *c, int i, int64_t nsteps, double s0, double s1, double s2) {
    double *ctrl = c->ctrl + 3 * i;
    ctrl[0] = s0;
    ctrl[1] = s1;
    ctrl[2] = s2;
    return nsteps > 0 ? step_fish(c, i, nsteps) : 0;
}

/* The explicit forces and medium velocity of fish idx[0..m) from their current state and
 * sensors (what reset does after placing them). */
int plant_update_force(const plant_ctx *c, int m, const int64_t *idx) {
    for (int r = 0; r < m; r++) {
        int rc = update_force(c, (int)idx[r]);
        if (rc) return rc;
    }
    return 0;
}
