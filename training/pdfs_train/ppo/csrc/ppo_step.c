/* PPO mini-batch steps for pdfs_train.ppo (ckernel.py loads this with ctypes).
 *
 * ppo_epoch runs a whole epoch in one call: for each mini-batch, the CleanRL PPO loss gradient
 * (clipped surrogate, optionally clipped value loss, entropy bonus) by hand, global-norm
 * clipping and torch.optim.Adam's step, on the agent's flat float32 parameter buffer.
 * ppo_forward is the rollout's forward pass, ppo_grad one gradient with the statistics. The
 * arithmetic is that of Agent.loss_and_grad + clip_grad_norm_ + Adam.step (agent.py) and of
 * npkernel.py; only the summation order of the matrix products differs (each sum runs in index
 * order, see lincomb_rows), the gradient norm is summed in double, and tanh is a rational
 * approximation (tanhv, within 6 ulp).
 *
 * Floating point: build without -ffast-math and with -ffp-contract=off (ckernel.py does), so
 * every float operation is one IEEE single operation in source order. The vector code below
 * (GCC/clang vector extensions) only runs independent lanes side by side, so its result does
 * not depend on the instruction set the compiler picks (tests/training/test_ppo_ckernel.py
 * compares the x86-64 baseline build with the -march=native one bit for bit).
 *
 * Parameter layout (Agent._shapes, row-major, out x in): W1 (2H x O; rows 0..H-1 actor,
 * H..2H-1 critic), b1 (2H), aW2 (H x H), ab2 (H), aW3 (A x H), ab3 (A), cW2 (H x H), cb2 (H),
 * cW3 (1 x H), cb3 (1), log_std (A).
 */

#include <math.h>
#include <stdint.h>
#if defined(__AVX__) || defined(__SSE2__)
#include <immintrin.h>
#endif
#include <stdlib.h>
#include <string.h>

#define PPO_STEP_ABI 1

/* Vectors of VW floats: the widest the target has (the results do not depend on it). GCC and
 * clang vector extensions; scalar operands of vector arithmetic are broadcast. */
#if defined(__AVX512F__)
#define VW 16
#elif defined(__AVX__)
#define VW 8
#else
#define VW 4   /* SSE2, NEON: 128-bit registers */
#endif
typedef float vf __attribute__((vector_size(4 * VW)));
typedef int32_t vi __attribute__((vector_size(4 * VW)));
static inline vf ldv(const float *p) { vf r; memcpy(&r, p, sizeof r); return r; }
static inline void stv(float *p, vf x) { memcpy(p, &x, sizeof x); }
static inline vf bcv(float s) { return s - (vf){0}; }   /* s - 0 == s, also for -0 */
/* lane-wise IEEE sqrt (correctly rounded, so the same bits as sqrtf on every path) */
static inline vf sqrtv(vf x)
{
#if VW == 16
    return (vf)_mm512_sqrt_ps((__m512)x);
#elif VW == 8
    return (vf)_mm256_sqrt_ps((__m256)x);
#elif defined(__SSE2__)
    return (vf)_mm_sqrt_ps((__m128)x);
#else
    vf r;
    for (int j = 0; j < VW; j++)
        r[j] = sqrtf(x[j]);
    return r;
#endif
}

/* lane-wise mask ? a : b (mask lanes are 0 or -1, as vector comparisons give) */
static inline vf selv(vi mask, vf a, vf b)
{
    vi ai, bi;
    memcpy(&ai, &a, sizeof ai);
    memcpy(&bi, &b, sizeof bi);
    vi r = (mask & ai) | (~mask & bi);
    vf out;
    memcpy(&out, &r, sizeof out);
    return out;
}

/* R linear combinations of the rows of M (k x n, row stride ms):
 *   out[r*os + 0:n] = sum_{i=0}^{k-1} a[r*ar + i*as] * M[i*ms + 0:n],
 * each sum in order i = 0, 1, ... (so the result is that of the plain scalar loop). Rows in
 * pairs that share the loads of M, columns in blocks of 4 vectors so that the 8 partial sums
 * stay in registers, then single vectors, then one by one. */
static void lincomb_rows(int R, float *restrict out, long os, const float *restrict a, long ar, long as,
                         const float *restrict M, long ms, int k, int n)
{
    int r = 0;
    for (; r + 2 <= R; r += 2) {
        const float *a0 = a + r * ar, *a1 = a0 + ar;
        float *o0 = out + r * os, *o1 = o0 + os;
        int c = 0;
        for (; c + 4 * VW <= n; c += 4 * VW) {
            vf s00 = {0}, s01 = s00, s02 = s00, s03 = s00, s10 = s00, s11 = s00, s12 = s00, s13 = s00;
            for (int i = 0; i < k; i++) {
                const float *m = M + i * ms + c;
                vf m0 = ldv(m), m1 = ldv(m + VW), m2 = ldv(m + 2 * VW), m3 = ldv(m + 3 * VW);
                float w0 = a0[i * as], w1 = a1[i * as];   /* scalar x vector: broadcast */
                s00 += w0 * m0; s01 += w0 * m1; s02 += w0 * m2; s03 += w0 * m3;
                s10 += w1 * m0; s11 += w1 * m1; s12 += w1 * m2; s13 += w1 * m3;
            }
            stv(o0 + c, s00); stv(o0 + c + VW, s01); stv(o0 + c + 2 * VW, s02); stv(o0 + c + 3 * VW, s03);
            stv(o1 + c, s10); stv(o1 + c + VW, s11); stv(o1 + c + 2 * VW, s12); stv(o1 + c + 3 * VW, s13);
        }
        for (; c + VW <= n; c += VW) {
            vf s0 = {0}, s1 = s0;
            for (int i = 0; i < k; i++) {
                vf m0 = ldv(M + i * ms + c);
                s0 += a0[i * as] * m0;
                s1 += a1[i * as] * m0;
            }
            stv(o0 + c, s0); stv(o1 + c, s1);
        }
        for (; c < n; c++) {
            float s0 = 0.0f, s1 = 0.0f;
            for (int i = 0; i < k; i++) {
                s0 += a0[i * as] * M[i * ms + c];
                s1 += a1[i * as] * M[i * ms + c];
            }
            o0[c] = s0; o1[c] = s1;
        }
    }
    if (r < R) {
        const float *a0 = a + r * ar;
        float *o0 = out + r * os;
        int c = 0;
        for (; c + 4 * VW <= n; c += 4 * VW) {
            vf s0 = {0}, s1 = s0, s2 = s0, s3 = s0;
            for (int i = 0; i < k; i++) {
                const float *m = M + i * ms + c;
                float w = a0[i * as];
                s0 += w * ldv(m); s1 += w * ldv(m + VW); s2 += w * ldv(m + 2 * VW); s3 += w * ldv(m + 3 * VW);
            }
            stv(o0 + c, s0); stv(o0 + c + VW, s1); stv(o0 + c + 2 * VW, s2); stv(o0 + c + 3 * VW, s3);
        }
        for (; c + VW <= n; c += VW) {
            vf s0 = {0};
            for (int i = 0; i < k; i++)
                s0 += a0[i * as] * ldv(M + i * ms + c);
            stv(o0 + c, s0);
        }
        for (; c < n; c++) {
            float s0 = 0.0f;
            for (int i = 0; i < k; i++)
                s0 += a0[i * as] * M[i * ms + c];
            o0[c] = s0;
        }
    }
}

/* out[0:n] = sum_b G[b*gs + 0:n], each sum in order b = 0, 1, ... */
static void colsum(float *restrict out, const float *restrict G, long gs, int B, int n)
{
    int c = 0;
    for (; c + VW <= n; c += VW) {
        vf s0 = {0};
        for (int b = 0; b < B; b++)
            s0 += ldv(G + b * gs + c);
        stv(out + c, s0);
    }
    for (; c < n; c++) {
        float s0 = 0.0f;
        for (int b = 0; b < B; b++)
            s0 += G[b * gs + c];
        out[c] = s0;
    }
}

/* tanh by the 13/6-degree rational interpolant used by Eigen (generic_fast_tanh_float) and
 * ONNX Runtime's MLAS: inputs clamped to [-9, 9] (tanh is +-1 in float beyond), the result to
 * [-1, 1], |x| < 4e-4 returns x; within 6 ulp of tanh (tests/training/test_ppo_ckernel.py).
 * Branch-free so that it vectorises. */
static inline vf tanhv(vf x)
{
    const vf hi = bcv(9.0f), lo = bcv(-9.0f);
    vf xc = selv(x > hi, hi, x);
    xc = selv(xc < lo, lo, xc);
    vf x2 = xc * xc;
    vf p = bcv(-2.76076847742355e-16f);
    p = p * x2 + 2.00018790482477e-13f;
    p = p * x2 + -8.60467152213735e-11f;
    p = p * x2 + 5.12229709037114e-08f;
    p = p * x2 + 1.48572235717979e-05f;
    p = p * x2 + 6.37261928875436e-04f;
    p = p * x2 + 4.89352455891786e-03f;
    p = p * xc;
    vf q = bcv(1.19825839466702e-06f);
    q = q * x2 + 1.18534705686654e-04f;
    q = q * x2 + 2.26843463243900e-03f;
    q = q * x2 + 4.89352518554385e-03f;
    vf r = p / q;
    r = selv(r > bcv(1.0f), bcv(1.0f), r);     /* the interpolant overshoots 1 by an ulp near |x| = 9 */
    r = selv(r < bcv(-1.0f), bcv(-1.0f), r);
    vf ax = selv(x < bcv(0.0f), -x, x);
    return selv(ax < bcv(4e-4f), x, r);
}

float ppo_tanh(float x)
{
    vf r = tanhv(bcv(x));
    return r[0];
}

/* y[0:n] = tanh(y + bias) */
static void bias_tanh(float *restrict y, const float *restrict bias, int n)
{
    int j = 0;
    for (; j + VW <= n; j += VW)
        stv(y + j, tanhv(ldv(y + j) + ldv(bias + j)));
    for (; j < n; j++)
        y[j] = ppo_tanh(y[j] + bias[j]);
}

/* g[0:n] *= 1 - h*h */
static void dtanh(float *restrict g, const float *restrict h, int n)
{
    int j = 0;
    for (; j + VW <= n; j += VW) {
        vf hv = ldv(h + j);
        stv(g + j, ldv(g + j) * (1.0f - hv * hv));
    }
    for (; j < n; j++)
        g[j] *= 1.0f - h[j] * h[j];
}

void ppo_tanh_n(const float *x, float *y, long n)
{
    for (long i = 0; i < n; i++)
        y[i] = ppo_tanh(x[i]);
}

int ppo_abi(void) { return PPO_STEP_ABI; }

/* scratch floats for one mini-batch of B */
long ppo_scratch_floats(int B, int O, int H, int A)
{
    (void)O;
    return (long)B * (2 * H) * 2      /* h1, g_z1 */
         + (long)B * H * 4            /* h2a, h2c, g_z2a, g_z2c */
         + (long)B * (2 * A + 2)      /* mu, g_mu, v, g_v */
         + (long)O * 2 * H * 2        /* W1T, g_W1T */
         + (long)H * H * 2            /* aW2T, cW2T */
         + (long)H * B * 2            /* h2aT, h2cT */
         + (long)B * (A + 1);         /* muT, vT */
}

struct layout {
    int O, H, A;
    long W1, b1, aW2, ab2, aW3, ab3, cW2, cb2, cW3, cb3, ls, n;
};

static struct layout make_layout(int O, int H, int A)
{
    struct layout L;
    L.O = O; L.H = H; L.A = A;
    long i = 0;
    L.W1 = i; i += 2L * H * O;
    L.b1 = i; i += 2L * H;
    L.aW2 = i; i += (long)H * H;
    L.ab2 = i; i += H;
    L.aW3 = i; i += (long)A * H;
    L.ab3 = i; i += A;
    L.cW2 = i; i += (long)H * H;
    L.cb2 = i; i += H;
    L.cW3 = i; i += H;
    L.cb3 = i; i += 1;
    L.ls = i; i += A;
    L.n = i;
    return L;
}

long ppo_param_count(int O, int H, int A) { return make_layout(O, H, A).n; }

/* 8 x 8 blocks by lane shuffles (exact: data movement only), other sizes element by element */
typedef float f8 __attribute__((vector_size(32)));
typedef int32_t i8 __attribute__((vector_size(32)));
#if defined(__clang__)
#define SHUF8(a, b, i0, i1, i2, i3, i4, i5, i6, i7) __builtin_shufflevector(a, b, i0, i1, i2, i3, i4, i5, i6, i7)
#else
#define SHUF8(a, b, i0, i1, i2, i3, i4, i5, i6, i7) __builtin_shuffle(a, b, (i8){i0, i1, i2, i3, i4, i5, i6, i7})
#endif

static void transpose8x8(float *restrict dst, long ds, const float *restrict src, long ss)
{
    f8 r[8], t[8], u[8];
    for (int j = 0; j < 8; j++)
        memcpy(&r[j], src + j * ss, sizeof r[j]);
    for (int j = 0; j < 8; j += 2) {
        t[j] = SHUF8(r[j], r[j + 1], 0, 8, 1, 9, 4, 12, 5, 13);
        t[j + 1] = SHUF8(r[j], r[j + 1], 2, 10, 3, 11, 6, 14, 7, 15);
    }
    for (int j = 0; j < 8; j += 4) {
        u[j] = SHUF8(t[j], t[j + 2], 0, 1, 8, 9, 4, 5, 12, 13);
        u[j + 1] = SHUF8(t[j], t[j + 2], 2, 3, 10, 11, 6, 7, 14, 15);
        u[j + 2] = SHUF8(t[j + 1], t[j + 3], 0, 1, 8, 9, 4, 5, 12, 13);
        u[j + 3] = SHUF8(t[j + 1], t[j + 3], 2, 3, 10, 11, 6, 7, 14, 15);
    }
    for (int j = 0; j < 4; j++) {
        f8 lo = SHUF8(u[j], u[j + 4], 0, 1, 2, 3, 8, 9, 10, 11);
        f8 hi = SHUF8(u[j], u[j + 4], 4, 5, 6, 7, 12, 13, 14, 15);
        memcpy(dst + j * ds, &lo, sizeof lo);
        memcpy(dst + (j + 4) * ds, &hi, sizeof hi);
    }
}

/* dst (cols x rows) = src (rows x cols) transposed */
static void transpose(float *restrict dst, const float *restrict src, int rows, int cols)
{
    if (VW >= 8 && rows % 8 == 0 && cols % 8 == 0) {
        for (int r0 = 0; r0 < rows; r0 += 8)
            for (int c0 = 0; c0 < cols; c0 += 8)
                transpose8x8(dst + (long)c0 * rows + r0, rows, src + (long)r0 * cols + c0, cols);
        return;
    }
    for (int r = 0; r < rows; r++)
        for (int c = 0; c < cols; c++)
            dst[(long)c * rows + r] = src[(long)r * cols + c];
}

/* Scratch of one mini-batch (ppo_scratch_floats floats), carved into named arrays. */
struct scratch {
    float *h1, *g_z1, *h2a, *h2c, *g_z2a, *g_z2c, *mu, *g_mu, *v, *g_v, *W1T, *g_W1T, *aW2T, *cW2T, *h2aT, *h2cT, *muT, *vT;
};

static struct scratch carve(const struct layout *L, int B, float *s)
{
    const int O = L->O, H = L->H, A = L->A, H2 = 2 * H;
    struct scratch S;
    S.h1 = s;    s += (long)B * H2;
    S.g_z1 = s;  s += (long)B * H2;
    S.h2a = s;   s += (long)B * H;
    S.h2c = s;   s += (long)B * H;
    S.g_z2a = s; s += (long)B * H;
    S.g_z2c = s; s += (long)B * H;
    S.mu = s;    s += (long)B * A;
    S.g_mu = s;  s += (long)B * A;
    S.v = s;     s += B;
    S.g_v = s;   s += B;
    S.W1T = s;   s += (long)O * H2;
    S.g_W1T = s; s += (long)O * H2;
    S.aW2T = s;  s += (long)H * H;
    S.cW2T = s;  s += (long)H * H;
    S.h2aT = s;  s += (long)H * B;
    S.h2cT = s;  s += (long)H * B;
    S.muT = s;   s += (long)A * B;
    S.vT = s;
    return S;
}

/* Forward pass of actor and critic for x (B x O): S->h1, h2a, h2c, mu (B x A), v (B). */
static void forward(const struct layout *L, const float *restrict th, int B, const float *restrict x,
                    const struct scratch *S)
{
    const int O = L->O, H = L->H, A = L->A, H2 = 2 * H;
    float *h1 = S->h1, *h2a = S->h2a, *h2c = S->h2c, *mu = S->mu, *v = S->v;
    float *W1T = S->W1T, *aW2T = S->aW2T, *cW2T = S->cW2T, *h2aT = S->h2aT, *h2cT = S->h2cT, *muT = S->muT, *vT = S->vT;
    const float *W1 = th + L->W1, *b1 = th + L->b1, *aW2 = th + L->aW2, *ab2 = th + L->ab2;
    const float *aW3 = th + L->aW3, *ab3 = th + L->ab3, *cW2 = th + L->cW2, *cb2 = th + L->cb2;
    const float *cW3 = th + L->cW3, *cb3 = th + L->cb3;

    transpose(W1T, W1, H2, O);
    transpose(aW2T, aW2, H, H);
    transpose(cW2T, cW2, H, H);
    lincomb_rows(B, h1, H2, x, O, 1, W1T, H2, O, H2);
    for (int b = 0; b < B; b++)
        bias_tanh(h1 + (long)b * H2, b1, H2);
    lincomb_rows(B, h2a, H, h1, H2, 1, aW2T, H, H, H);
    lincomb_rows(B, h2c, H, h1 + H, H2, 1, cW2T, H, H, H);
    for (int b = 0; b < B; b++) {
        bias_tanh(h2a + (long)b * H, ab2, H);
        bias_tanh(h2c + (long)b * H, cb2, H);
    }
    /* heads over the batch (B lanes): mu[b][a] = sum_i h2a[b][i] aW3[a][i], in order i */
    transpose(h2aT, h2a, B, H);
    transpose(h2cT, h2c, B, H);
    lincomb_rows(A, muT, B, aW3, H, 1, h2aT, B, H, B);
    lincomb_rows(1, vT, B, cW3, H, 1, h2cT, B, H, B);
    for (int b = 0; b < B; b++) {
        for (int a = 0; a < A; a++)
            mu[b * A + a] = muT[(long)a * B + b] + ab3[a];
        v[b] = vT[b] + cb3[0];
    }
}

/* Gradient of the PPO loss for one mini-batch of B into g (length L.n); advantages already
 * normalised. ratio/logratio (B each) and losses (2) may be NULL. */
static void grad_one(const struct layout *L, const float *restrict th, float *restrict g, float *restrict s,
                     int B, const float *restrict x, const float *restrict act, const float *restrict old_lp,
                     const float *restrict adv, const float *restrict ret, const float *restrict old_v,
                     float clip_coef, float ent_coef, float vf_coef, int clip_vloss,
                     float *restrict ratio_out, float *restrict logratio_out, double *restrict losses)
{
    const int O = L->O, H = L->H, A = L->A, H2 = 2 * H;
    const struct scratch S = carve(L, B, s);
    float *h1 = S.h1, *g_z1 = S.g_z1, *h2a = S.h2a, *h2c = S.h2c, *g_z2a = S.g_z2a, *g_z2c = S.g_z2c;
    float *mu = S.mu, *g_mu = S.g_mu, *v = S.v, *g_v = S.g_v, *g_W1T = S.g_W1T;
    const float *aW2 = th + L->aW2, *aW3 = th + L->aW3, *cW2 = th + L->cW2, *cW3 = th + L->cW3, *ls = th + L->ls;

    forward(L, th, B, x, &S);

    /* loss terms (as npkernel.grad_only) */
    float ls_sum = 0.0f;
    for (int a = 0; a < A; a++)
        ls_sum += ls[a];
    const float lp_const = (float)(0.5 * A * log(2.0 * M_PI));
    const float ls_term = ls_sum + lp_const;
    const float lo = 1.0f - clip_coef, hi = 1.0f + clip_coef;
    const float inv_B = (float)(-1.0 / B);
    float g_ls[16];
    for (int a = 0; a < A; a++)
        g_ls[a] = 0.0f;
    float inv_std[16];
    for (int a = 0; a < A; a++)
        inv_std[a] = expf(-ls[a]);
    const float vscale = (float)(vf_coef / B);
    double pg_sum = 0.0, v_sum = 0.0;
    for (int b = 0; b < B; b++) {
        float u[16], uu[16], su = 0.0f;
        for (int a = 0; a < A; a++) {
            u[a] = (act[b * A + a] - mu[b * A + a]) * inv_std[a];
            uu[a] = u[a] * u[a];
            su += uu[a];
        }
        float lr = su * -0.5f;
        lr -= ls_term;
        lr -= old_lp[b];
        float ratio = expf(lr);
        float pg1 = adv[b] * ratio;
        float rc = ratio < lo ? lo : (ratio > hi ? hi : ratio);
        float pg2 = adv[b] * rc;
        float gl = (pg1 <= pg2 ? pg1 : 0.0f) * inv_B;
        for (int a = 0; a < A; a++) {
            g_mu[b * A + a] = u[a] * inv_std[a] * gl;
            g_ls[a] += (uu[a] - 1.0f) * gl;
        }
        float e1 = v[b] - ret[b], gv;
        if (clip_vloss) {
            float dv = v[b] - old_v[b];
            float dvc = dv < -clip_coef ? -clip_coef : (dv > clip_coef ? clip_coef : dv);
            float e2 = (old_v[b] - ret[b]) + dvc;
            gv = (e1 * e1 >= e2 * e2) ? e1 : (fabsf(dv) <= clip_coef ? e2 : 0.0f);
            if (losses)
                v_sum += e1 * e1 >= e2 * e2 ? e1 * e1 : e2 * e2;
        } else {
            gv = e1;
            if (losses)
                v_sum += e1 * e1;
        }
        if (losses)
            pg_sum -= pg1 <= pg2 ? pg1 : pg2;
        g_v[b] = gv * vscale;
        if (ratio_out) ratio_out[b] = ratio;
        if (logratio_out) logratio_out[b] = lr;
    }
    for (int a = 0; a < A; a++)
        g[L->ls + a] = g_ls[a] - ent_coef;
    if (losses) {
        losses[0] = pg_sum / B;          /* CleanRL pg_loss: mean of max(-adv r, -adv clip(r)) */
        losses[1] = 0.5 * v_sum / B;     /* v_loss: 0.5 mean of the (clipped) squared error */
    }

    /* heads */
    lincomb_rows(A, g + L->aW3, H, g_mu, 1, A, h2a, H, B, H);
    for (int a = 0; a < A; a++) {
        float sb = 0.0f;
        for (int b = 0; b < B; b++)
            sb += g_mu[b * A + a];
        g[L->ab3 + a] = sb;
    }
    lincomb_rows(1, g + L->cW3, H, g_v, 1, 1, h2c, H, B, H);
    {
        float sb = 0.0f;
        for (int b = 0; b < B; b++)
            sb += g_v[b];
        g[L->cb3] = sb;
    }
    /* back through the second hidden layers */
    lincomb_rows(B, g_z2a, H, g_mu, A, 1, aW3, H, A, H);
    lincomb_rows(B, g_z2c, H, g_v, 1, 1, cW3, H, 1, H);
    for (int b = 0; b < B; b++) {
        dtanh(g_z2a + (long)b * H, h2a + (long)b * H, H);
        dtanh(g_z2c + (long)b * H, h2c + (long)b * H, H);
    }
    lincomb_rows(H, g + L->aW2, H, g_z2a, 1, H, h1, H2, B, H);
    lincomb_rows(H, g + L->cW2, H, g_z2c, 1, H, h1 + H, H2, B, H);
    colsum(g + L->ab2, g_z2a, H, B, H);
    colsum(g + L->cb2, g_z2c, H, B, H);
    /* back through the first layer */
    lincomb_rows(B, g_z1, H2, g_z2a, H, 1, aW2, H, H, H);
    lincomb_rows(B, g_z1 + H, H2, g_z2c, H, 1, cW2, H, H, H);
    for (int b = 0; b < B; b++)
        dtanh(g_z1 + (long)b * H2, h1 + (long)b * H2, H2);
    lincomb_rows(O, g_W1T, H2, x, 1, O, g_z1, H2, B, H2);
    transpose(g + L->W1, g_W1T, O, H2);
    colsum(g + L->b1, g_z1, H2, B, H2);
}

static int check_dims(int O, int H, int A, int B)
{
    if (O < 1 || H < 8 || H % 8 != 0 || A < 1 || A > 16 || B < 1)
        return -1;
    return 0;
}

/* One mini-batch gradient: grad receives d loss / d theta; ratio, logratio (B each) and
 * losses (pg_loss, v_loss) are filled where not NULL. Returns 0, or -1 for bad dimensions,
 * -2 when out of memory. */
int ppo_grad(int O, int H, int A, int B, const float *theta, float *grad,
             const float *x, const float *act, const float *old_lp, const float *adv, const float *ret,
             const float *old_v, float clip_coef, float ent_coef, float vf_coef, int clip_vloss,
             float *ratio, float *logratio, double *losses)
{
    if (check_dims(O, H, A, B))
        return -1;
    struct layout L = make_layout(O, H, A);
    float *s = malloc(sizeof(float) * ppo_scratch_floats(B, O, H, A));
    if (!s)
        return -2;
    grad_one(&L, theta, grad, s, B, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss,
             ratio, logratio, losses);
    free(s);
    return 0;
}

/* Actor mean mu (B x A) and value v (B) for x (B x O) (the rollout's forward pass). Returns 0,
 * -1 for bad dimensions, -2 out of memory. */
int ppo_forward(int O, int H, int A, int B, const float *theta, const float *x, float *mu, float *v)
{
    if (check_dims(O, H, A, B))
        return -1;
    struct layout L = make_layout(O, H, A);
    float *s = malloc(sizeof(float) * ppo_scratch_floats(B, O, H, A));
    if (!s)
        return -2;
    const struct scratch S = carve(&L, B, s);
    forward(&L, theta, B, x, &S);
    memcpy(mu, S.mu, sizeof(float) * (size_t)B * A);
    memcpy(v, S.v, sizeof(float) * (size_t)B);
    free(s);
    return 0;
}

/* n_mb mini-batch steps (one epoch): for each k, the gradient of mini-batch k (inputs are
 * [n_mb][B][...] contiguous, advantages normalised), global-norm clipping to max_grad_norm
 * (norm accumulated in double), and Adam step t0 + k + 1 (as agent.Adam / npkernel: m, v,
 * bias corrections 1 - beta^t in double, eps outside the sqrt). theta, m, v updated in place;
 * grad holds the last clipped gradient. Returns 0, -1 for bad dimensions, -2 out of memory. */
int ppo_epoch(int O, int H, int A, int B, int n_mb, float *theta, float *grad, float *m, float *v,
              const float *x, const float *act, const float *old_lp, const float *adv, const float *ret,
              const float *old_v, float clip_coef, float ent_coef, float vf_coef, int clip_vloss,
              double max_grad_norm, double lr, double beta1, double beta2, double eps, long t0)
{
    if (check_dims(O, H, A, B) || n_mb < 0)
        return -1;
    struct layout L = make_layout(O, H, A);
    float *s = malloc(sizeof(float) * ppo_scratch_floats(B, O, H, A));
    if (!s)
        return -2;
    const long n = L.n;
    const float omb1 = (float)(1.0 - beta1), omb2 = (float)(1.0 - beta2), fb2 = (float)beta2;
    const float feps = (float)eps;
    for (int k = 0; k < n_mb; k++) {
        long off = (long)k * B;
        grad_one(&L, theta, grad, s, B, x + off * O, act + off * A, old_lp + off, adv + off, ret + off,
                 old_v + off, clip_coef, ent_coef, vf_coef, clip_vloss, NULL, NULL, NULL);
        /* sum of squares in double: 8 partial sums (element i into sum i % 8), then added in order */
        double part[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        long i = 0;
        for (; i + 8 <= n; i += 8)
            for (int j = 0; j < 8; j++)
                part[j] += (double)grad[i + j] * (double)grad[i + j];
        for (; i < n; i++)
            part[i % 8] += (double)grad[i] * (double)grad[i];
        double ss = 0.0;
        for (int j = 0; j < 8; j++)
            ss += part[j];
        double coef = max_grad_norm / (sqrt(ss) + 1e-6);
        if (coef < 1.0) {
            float fc = (float)coef;
            for (i = 0; i < n; i++)
                grad[i] *= fc;
        }
        long t = t0 + k + 1;
        double bc1 = 1.0 - pow(beta1, (double)t);
        double bc2 = 1.0 - pow(beta2, (double)t);
        const float c2 = (float)(1.0 / sqrt(bc2)), c1 = (float)(lr / bc1);
        for (i = 0; i + VW <= n; i += VW) {
            vf gi = ldv(grad + i), mi = ldv(m + i), vv = ldv(v + i);
            mi += (gi - mi) * omb1;
            vv = vv * fb2 + gi * gi * omb2;
            stv(m + i, mi);
            stv(v + i, vv);
            stv(theta + i, ldv(theta + i) - mi / (sqrtv(vv) * c2 + feps) * c1);
        }
        for (; i < n; i++) {
            float gi = grad[i];
            float tm = (gi - m[i]) * omb1;
            m[i] += tm;
            float tv = gi * gi * omb2;
            v[i] = v[i] * fb2 + tv;
            float den = sqrtf(v[i]) * c2 + feps;
            theta[i] -= m[i] / den * c1;
        }
    }
    free(s);
    return 0;
}
