"""The explicit tail force: Lighthill's reactive force, a Wagner lag, and a wake memory.

MuJoCo's fluid model is stateless and carries no reactive thrust of the caudal fin (its
ellipsoid model lacks the acceleration part of added mass, docs/plant.md), so the fin's thrust
is added here as a force at the trailing edge, recomputed every `force_update_steps` physics
steps and held in between.

1. Lighthill's large-amplitude elongated-body theory (Lighthill 1971, "Large-amplitude
   elongated-body theory of fish locomotion", Proc. R. Soc. B 179; vector form as in
   Candelier, Boyer & Leroyer 2011, J. Fluid Mech. 674). At the trailing edge, with V the
   edge's velocity relative to the water, t the unit tangent pointing tailwards along the fin
   and n the lateral normal, u = V.t and w = V.n (w = dh/dt + U dh/dx in the small-amplitude
   limit), and m = pi rho s^2 / 4 the added mass per length (s the fin span), the force on the
   fish from the momentum shed into the wake is

       F = m (w u n - w^2 t / 2).

   Swimming forward, u ~ -U: the n-part damps the tail's lateral motion and the -t part is the
   thrust, whose mean is Lighthill's m/2 [<(dh/dt)^2> - U^2 <(dh/dx)^2>].

2. Wagner lag. The force from the shed vorticity does not follow the fin's motion at once.
   Wagner's indicial function in R. T. Jones' two-state approximation (Jones 1938, NACA Report
   681),

       phi(s) = 1 - 0.165 e^(-0.0455 s) - 0.335 e^(-0.3 s),   s = U t / b,

   filters the force (both fin-frame components): F = 0.5 F_qs + 0.165 z1 + 0.335 z2 with
   dz_i/dt = (beta_i U / b)(F_qs - z_i), U = |V| (at least `wagner_min_speed_m_s`), b the fin's
   semichord. Its step response is phi, its steady gain 1: the mean thrust stays Lighthill's,
   the oscillating lateral part is attenuated and delayed as by Theodorsen's C(k), and a change
   of gait reaches full thrust only after the lag (the phase lag between commanded and realised
   wake of E.4).

3. Wake memory with asymmetric recovery (paper, appendix E.4). After a frequency decrease the
   strong, dense old wake deflects the new, slower vortices and the wake needs several cycles
   to reorganise; after an increase the weak old wake is overrun within about a cycle, with
   mild deflections. Modelled as a wake frequency f_w that follows the tail-beat frequency f
   (measured from the fin's zero crossings of w, once per half cycle) with a time constant of
   `wake_cycles_up` cycles when f > f_w and `wake_cycles_down` cycles when f < f_w, and a thrust
   efficiency that drops with the mismatch mu = (f_w - f) / (f_w + f):

       eta = 1 - loss_down max(mu, 0) - loss_up max(-mu, 0),   F <- eta F
   (defaults: 1 and 4 cycles, losses 0.15 and 1.0).

   In steady swimming f_w = f and eta = 1, so the memory changes transients only; the surrogate's
   three regimes (constant / increasing / decreasing frequency) see three different responses.
   Amplitude changes at a constant frequency do not trigger it (vortex spacing, the quantity
   E.4 is about, depends on the frequency).

   What counts as a half cycle. A zero crossing of w counts only after |w| has exceeded
   `wake_arm_w_m_s` since the last counted one (a tail beat, not the jitter of a still or
   drifting tail), and a half period is timed only between two counted crossings: the first
   crossing after a reset or after the tail was still only starts the clock. No crossing for
   `wake_max_half_period_s` means the tail is still, read as the frequency f_rest = 0.5 / that
   period; a reset puts the wake at that state of a fish at rest (f_w = f_rest, eta = 1). So a
   fish that has rested for any time starts swimming from the same wake state, whether it was
   reset a moment ago or has waited for minutes (a replay of a trial log, `pdfs plant fit`,
   meets the state the emulator's fish had at the trial's start).
"""

from __future__ import annotations

import math

import numpy as np

from .params import PlantParams

__all__ = ["TailForce", "JONES_A", "JONES_B"]

JONES_A = (0.165, 0.335)  # R. T. Jones (1938) two-state approximation of Wagner's function
JONES_B = (0.0455, 0.3)


class TailForce:
    """Vectorised over n fish. All state arrays have a leading fish axis."""

    def __init__(self, n: int, p: PlantParams):
        self.n = n
        self.m = p.fin_added_mass_per_length
        self.inv_b = 1.0 / p.fin_semichord_m
        self.wagner = bool(p.wagner)
        self.v_min = p.wagner_min_speed_m_s
        self.memory = bool(p.wake_memory)
        self.alpha_up = 1.0 - math.exp(-0.5 / p.wake_cycles_up)  # per half cycle
        self.alpha_dn = 1.0 - math.exp(-0.5 / p.wake_cycles_down)
        self.loss_up = p.wake_loss_up
        self.loss_dn = p.wake_loss_down
        self.min_half = p.wake_min_half_period_s
        self.max_half = p.wake_max_half_period_s
        self.f_rest = 0.5 / p.wake_max_half_period_s
        self.arm_w = p.wake_arm_w_m_s
        self.z1 = np.zeros((n, 2))  # Jones lag states of the force (thrust, lateral)
        self.z2 = np.zeros((n, 2))
        self.w_prev = np.zeros(n)
        self.t_prev = np.zeros(n)
        self.t_cross = np.zeros(n)
        self.f_tail = np.zeros(n)  # last measured tail-beat frequency, Hz
        self.f_wake = np.full(n, self.f_rest)  # wake memory state, Hz
        self.eta = np.ones(n)  # thrust efficiency from the wake memory
        self.armed = np.zeros(n)  # 1: |w| has exceeded arm_w since the last counted crossing
        self.has_ref = np.zeros(n)  # 1: t_cross is a counted crossing (a half period can be timed)

    def reset(self, idx: np.ndarray) -> None:
        for a in (self.z1, self.z2, self.w_prev, self.t_prev, self.t_cross, self.f_tail, self.armed, self.has_ref):
            a[idx] = 0.0
        self.f_wake[idx] = self.f_rest
        self.eta[idx] = 1.0

    def update(self, idx: np.ndarray, t: np.ndarray, vx: np.ndarray, vy: np.ndarray):
        """Advance the lag and wake states of fish `idx` to time t (s) and return the force.

        vx, vy: the trailing edge's velocity relative to the water in the fin frame (x along
        the fin towards the head, y its left normal). Returns (Fx, Fy) in the fin frame, N.
        """
        u = -vx  # along the tailward tangent t = -x
        w = vy
        dt = t - self.t_prev[idx]
        if self.memory:
            self._wake(idx, t, dt, w)
            scale = self.m * self.eta[idx]
        else:
            scale = self.m
        fx = 0.5 * scale * w * w  # -t component: thrust
        fy = scale * w * u  # n component
        if self.wagner:
            rate = np.maximum(np.sqrt(u * u + w * w), self.v_min) * self.inv_b * dt
            k1 = (1.0 - np.exp(-JONES_B[0] * rate))[:, None]
            k2 = (1.0 - np.exp(-JONES_B[1] * rate))[:, None]
            f = np.stack([fx, fy], axis=1)
            z1 = self.z1[idx]
            z2 = self.z2[idx]
            z1 += k1 * (f - z1)
            z2 += k2 * (f - z2)
            self.z1[idx] = z1
            self.z2[idx] = z2
            out = (1.0 - JONES_A[0] - JONES_A[1]) * f + JONES_A[0] * z1 + JONES_A[1] * z2
            fx, fy = out[:, 0], out[:, 1]
        self.w_prev[idx] = w
        self.t_prev[idx] = t
        return fx, fy

    def _wake(self, idx: np.ndarray, t: np.ndarray, dt: np.ndarray, w: np.ndarray) -> None:
        wp = self.w_prev[idx]
        crossed = ((wp * w < 0.0) | ((wp != 0.0) & (w == 0.0))) & (self.armed[idx] != 0.0)
        # the crossing time, interpolated inside the last update interval
        lam = np.where(crossed, wp / np.where(crossed, wp - w, 1.0), 0.0)
        tc = self.t_prev[idx] + lam * dt
        ref = self.has_ref[idx] != 0.0
        start = crossed & ~ref  # the first counted crossing after rest starts the clock
        if start.any():
            js = idx[start]
            self.has_ref[js], self.armed[js], self.t_cross[js] = 1.0, 0.0, tc[start]
        tcross = self.t_cross[idx]
        half = tc - tcross
        ok = crossed & ref & (half >= self.min_half)
        still = ~ok & (t - tcross > self.max_half)
        event = ok | still
        if event.any():
            tc = np.where(ok, tc, t)
            e = np.flatnonzero(event)
            ie = idx[e]
            f = np.where(ok[e], 0.5 / np.where(ok[e], half[e], 1.0), self.f_rest)
            fw = self.f_wake[ie]
            fw = fw + np.where(f > fw, self.alpha_up, self.alpha_dn) * (f - fw)
            mu = (fw - f) / (fw + f)
            self.eta[ie] = 1.0 - self.loss_dn * np.maximum(mu, 0.0) - self.loss_up * np.maximum(-mu, 0.0)
            self.f_wake[ie] = fw
            self.f_tail[ie] = np.where(ok[e], f, 0.0)
            self.t_cross[ie] = tc[e]
            self.armed[idx[ok]] = 0.0
            self.has_ref[idx[still]] = 0.0
        big = np.abs(w) > self.arm_w
        self.armed[idx[big]] = 1.0
