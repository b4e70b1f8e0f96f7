"""cpg_v1 in NumPy (float64), vectorised over a leading fish axis: the port of
`firmware/src/core/cpg.c` (docs/contracts.md section 3; its constants in pdfs_core.spec.cpg_v1,
the act_v1 mapping and clamp in pdfs_core.spec.act_v1). The shared vectors in
`spec/vectors/cpg_v1.json` (scripts/gen_cpg_vectors.py) are produced by this file and checked
against the C implementation (tolerance 1e-4 rad: C runs float32).

Per 1 ms step, in this order:
  1. nu, r, b: `xdot += dt * a (a/4 (X - x) - xdot); x += dt * xdot` (a = 20 /s; r and b use
     a_stop = 40 /s while stopping);
  2. phases, Jacobi (all from the old phases, with the new nu):
     `phi_i += dt (2 pi nu + sum_j W sin(phi_j - phi_i - psi_ij))`, W = 4 /s, neighbours only,
     psi_{i,i-1} = +pi/3, psi_{i-1,i} = -pi/3 (joint i lags joint i-1 by pi/3);
  3. lead wrap: if phi_0 >= 2 pi, subtract 2 pi from every phase, `wrapped` = True, and a queued
     gait becomes the target.
Output theta_i = b + r sin(phi_i). Start: all zero, phi_i = -i pi/3.

Gaits (F Hz, A rad, B rad) are clamped into act_v1 (F 1..5, A 10..30 deg, |B| <= 10 deg; NaN
-> the lower bound, bias 0) as the firmware does. `queue_gait` is cycle-locked (applies at the
next wrap, or at once when at rest: R == 0, r < 1e-3, |rdot| < 1e-3); `apply_gait` applies now
(the decision made at a wrap, contracts.md section 4) and drops a queued gait; `stop` sets
R = B = 0 now, keeps nu, switches r and b to a_stop and drops a queued gait.
"""

from __future__ import annotations

import math

import numpy as np

from pdfs_core.spec.act_v1 import action_to_gait, clamp_gait
from pdfs_core.spec.cpg_v1 import CPG_A, CPG_A_STOP, CPG_DT, CPG_W, LAG, REST_EPS

__all__ = ["Cpg", "action_to_gait", "clamp_gait", "CPG_DT", "CPG_A", "CPG_A_STOP", "CPG_W", "LAG"]

TWO_PI = 2.0 * math.pi


class Cpg:
    """n independent cpg_v1 oscillator chains. All state is float64 with a leading n axis."""

    def __init__(self, n: int = 1, a: float = CPG_A, a_stop: float = CPG_A_STOP, w: float = CPG_W,
                 dt: float = CPG_DT):
        if n < 1:
            raise ValueError(f"Cpg needs n >= 1, got {n}")
        self.n = int(n)
        self.a, self.a_stop, self.w, self.dt = float(a), float(a_stop), float(w), float(dt)
        self.phi = np.zeros((self.n, 3))
        self.x = np.zeros((self.n, 3))  # nu, r, b
        self.xd = np.zeros((self.n, 3))  # their rates
        self.targets = np.zeros((self.n, 3))  # F, R, B
        self.queued = np.zeros((self.n, 3))
        self.has_queued = np.zeros(self.n, dtype=bool)
        self.stopping = np.zeros(self.n, dtype=bool)
        self.wrapped = np.zeros(self.n, dtype=bool)  # did the last step wrap
        self._clib = False           # not looked up yet (see _c_lib)
        self._c_consts = None
        self.reset()

    # ---- state ---------------------------------------------------------------------------
    def reset(self, idx=None) -> None:
        """Back to the initial state (rest, phi_i = -i pi/3) for fish idx (default all)."""
        ix = self._ix(idx)
        self.phi[ix] = -np.arange(3) * LAG
        for arr in (self.x, self.xd, self.targets, self.queued):
            arr[ix] = 0.0
        self.has_queued[ix] = False
        self.stopping[ix] = False
        self.wrapped[ix] = False

    @property
    def state(self) -> dict:
        return {
            "phi": self.phi.copy(), "nu": self.x[:, 0].copy(), "nudot": self.xd[:, 0].copy(),
            "r": self.x[:, 1].copy(), "rdot": self.xd[:, 1].copy(), "b": self.x[:, 2].copy(),
            "bdot": self.xd[:, 2].copy(), "targets": self.targets.copy(),
            "queued": np.where(self.has_queued[:, None], self.queued, np.nan),
            "stopping": self.stopping.copy(), "wrapped": self.wrapped.copy(),
        }

    def at_rest(self) -> np.ndarray:
        return (self.targets[:, 1] == 0.0) & (self.x[:, 1] < REST_EPS) & (np.abs(self.xd[:, 1]) < REST_EPS)

    def theta(self) -> np.ndarray:
        """Joint angles (n, 3), rad: b + r sin(phi_i)."""
        return self.x[:, 2:3] + self.x[:, 1:2] * np.sin(self.phi)

    # ---- commands --------------------------------------------------------------------------
    def _ix(self, idx) -> np.ndarray:
        if idx is None:
            return np.arange(self.n)
        ix = np.asarray(idx)
        if ix.dtype == bool:
            ix = np.flatnonzero(ix)
        return ix.reshape(-1).astype(np.int64)

    def _gaits(self, gait, ix) -> np.ndarray:
        g = np.asarray(gait, dtype=float)
        if g.shape == (3,):
            g = np.broadcast_to(g, (len(ix), 3))
        if g.shape != (len(ix), 3):
            raise ValueError(f"gait must have shape ({len(ix)}, 3) or (3,), got {g.shape}")
        return clamp_gait(g)

    def _set_target(self, ix, g) -> None:
        self.targets[ix] = g
        self.stopping[ix] = False

    def queue_gait(self, F_hz, A_rad, B_rad=0.0, idx=None) -> None:
        """Cycle-locked: the gait becomes the target at the next lead wrap (at once at rest).
        A later queue replaces an earlier one. Scalars or arrays over idx."""
        ix = self._ix(idx)
        g = self._gaits(np.stack(np.broadcast_arrays(np.asarray(F_hz, float), np.asarray(A_rad, float),
                                                     np.asarray(B_rad, float)), axis=-1), ix)
        rest = self.at_rest()[ix]
        self._set_target(ix[rest], g[rest])
        self.has_queued[ix[rest]] = False
        self.queued[ix[~rest]] = g[~rest]
        self.has_queued[ix[~rest]] = True

    def apply_gait(self, F_hz, A_rad, B_rad=0.0, idx=None) -> None:
        """The target now (a decision made at a wrap); drops any queued gait."""
        ix = self._ix(idx)
        g = self._gaits(np.stack(np.broadcast_arrays(np.asarray(F_hz, float), np.asarray(A_rad, float),
                                                     np.asarray(B_rad, float)), axis=-1), ix)
        self._set_target(ix, g)
        self.has_queued[ix] = False

    def queue_action(self, a, idx=None) -> None:
        g = action_to_gait(a)
        self.queue_gait(g[..., 0], g[..., 1], g[..., 2], idx=idx)

    def apply_action(self, a, idx=None) -> None:
        g = action_to_gait(a)
        self.apply_gait(g[..., 0], g[..., 1], g[..., 2], idx=idx)

    def start_steady(self, F_hz, A_rad, B_rad=0.0, idx=None) -> None:
        """Simulation convenience (not part of the firmware): put fish idx straight into the
        converged state of a gait (nu = F, r = A, b = B, rates 0, phases -i pi/3 apart)."""
        ix = self._ix(idx)
        g = self._gaits(np.stack(np.broadcast_arrays(np.asarray(F_hz, float), np.asarray(A_rad, float),
                                                     np.asarray(B_rad, float)), axis=-1), ix)
        self.reset(ix)
        self.x[ix] = g
        self._set_target(ix, g)

    def stop(self, idx=None) -> None:
        """R = B = 0 at once (never cycle-locked), nu kept, r and b converge with a_stop."""
        ix = self._ix(idx)
        self.targets[ix, 1] = 0.0
        self.targets[ix, 2] = 0.0
        self.stopping[ix] = True
        self.has_queued[ix] = False

    # ---- integration ------------------------------------------------------------------------
    def step(self, mask=None) -> np.ndarray:
        """One 1 ms step for all fish (or those where mask is True; the others keep their state
        and report wrapped False). Returns wrapped (n,) bool."""
        if mask is None:
            self._step(None)
        else:
            m = np.asarray(mask, dtype=bool)
            if m.all():
                self._step(None)
            else:
                self._step(np.flatnonzero(m))
        return self.wrapped.copy()

    def advance(self, mask, limit) -> tuple[np.ndarray, np.ndarray]:
        """Steps each fish where `mask` (a bool or an (n,) array) is True until it has taken
        `limit` steps (an int or an (n,) array) or a step wraps its lead phase, whichever comes
        first (the wrapping step counts); the others keep their state. Returns (took (n,) int64, wrapped (n,) bool: the
        fish whose last step wrapped). What `step` does, one call per millisecond; here in C
        (`ccpg`, csrc/cpg_step.c) when the plant's C kernels build, in NumPy otherwise."""
        m = np.array(np.broadcast_to(np.asarray(mask, dtype=bool), (self.n,)))
        lim = np.ascontiguousarray(np.broadcast_to(np.asarray(limit, dtype=np.int64), (self.n,)))
        took = np.zeros(self.n, np.int64)
        wrapped = np.zeros(self.n, bool)
        lib = self._c_lib()
        if lib is not None:
            from . import ccpg

            if self._c_consts is None:
                self._c_consts = ccpg.consts(self, LAG, TWO_PI)
            ccpg.advance(lib, self._c_consts, self, m, lim, took, wrapped)
            self.wrapped = wrapped.copy()
            return took, wrapped
        m &= lim > 0
        while m.any():
            wr = self.step(m)
            took[m] += 1
            wrapped[m] = wr[m]
            m &= ~wr & (took < lim)
        return took, wrapped

    def __getstate__(self) -> dict:
        st = dict(self.__dict__)
        st["_clib"], st["_c_consts"] = False, None    # a ctypes handle does not pickle
        return st

    def _c_lib(self):
        """The C CPG kernel, or None: the NumPy step (no compiler, or PDFS_PLANT_BACKEND=python)."""
        if self._clib is False:
            from .engine import resolve_backend

            lib = None
            if resolve_backend(None) == "c":
                from . import ccpg
                from .cstep import PlantBackendUnavailable

                try:
                    lib = ccpg.load()
                except PlantBackendUnavailable as e:
                    import logging

                    logging.getLogger(__name__).warning("C CPG kernel unavailable, stepping the CPG in NumPy: %s", e)
            self._clib = lib
        return self._clib

    def _step(self, ix) -> None:
        dt = self.dt
        if ix is None:
            x, xd, phi, tgt, stop = self.x, self.xd, self.phi, self.targets, self.stopping
        else:
            x, xd, phi, tgt, stop = self.x[ix], self.xd[ix], self.phi[ix], self.targets[ix], self.stopping[ix]
        if stop.any():
            a = np.where(stop[:, None], np.array([self.a, self.a_stop, self.a_stop]), self.a)
        else:
            a = self.a
        xd += dt * a * (0.25 * a * (tgt - x) - xd)
        x += dt * xd
        w = self.w
        base = TWO_PI * x[:, 0]
        d01 = np.sin(phi[:, 1] - phi[:, 0] + LAG)  # j = 1 on i = 0: psi_01 = -pi/3
        d10 = np.sin(phi[:, 0] - phi[:, 1] - LAG)  # j = 0 on i = 1: psi_10 = +pi/3
        d12 = np.sin(phi[:, 2] - phi[:, 1] + LAG)
        d21 = np.sin(phi[:, 1] - phi[:, 2] - LAG)
        phi[:, 0] += dt * (base + w * d01)
        phi[:, 1] += dt * (base + w * (d10 + d12))
        phi[:, 2] += dt * (base + w * d21)
        wr = phi[:, 0] >= TWO_PI
        if ix is None:
            self.wrapped = wr
        else:
            self.x[ix], self.xd[ix], self.phi[ix] = x, xd, phi
            self.wrapped = np.zeros(self.n, dtype=bool)
            self.wrapped[ix] = wr
        if wr.any():
            w_ix = np.flatnonzero(self.wrapped)
            self.phi[w_ix] -= TWO_PI
            q = w_ix[self.has_queued[w_ix]]
            if len(q):
                self.targets[q] = self.queued[q]
                self.stopping[q] = False
                self.has_queued[q] = False

    # ---- shared vectors ------------------------------------------------------------------------
    @staticmethod
    def reference_vectors(sample_every: int = 10) -> list[dict]:
        """The cpg_v1 scenarios of spec/vectors/cpg_v1.json: a list of
        {name, description, n_steps, events, samples, wraps}. Event {"step": k, "op": "queue" |
        "apply" | "stop", "gait": [F, A, B]} is issued after k steps (before step k+1); sample
        {"step": k, ...} is the state after k steps (k = 0: the initial state)."""
        deg = math.radians
        scenarios = [
            ("start_from_rest", "queue (2 Hz, 20 deg, 0) at rest: applies at once", 1500,
             [(0, "queue", (2.0, deg(20), 0.0))]),
            ("freq_step_up", "2 -> 4 Hz at 20 deg, queued mid-cycle: applies at the next wrap", 2500,
             [(0, "queue", (2.0, deg(20), 0.0)), (1234, "queue", (4.0, deg(20), 0.0))]),
            ("freq_step_down", "4 -> 2 Hz at 20 deg, queued mid-cycle", 2500,
             [(0, "queue", (4.0, deg(20), 0.0)), (1234, "queue", (2.0, deg(20), 0.0))]),
            ("amp_bias_change", "3 Hz: 10 -> 30 deg and bias 0 -> 10 deg, queued", 2000,
             [(0, "queue", (3.0, deg(10), 0.0)), (800, "queue", (3.0, deg(30), deg(10)))]),
            ("stop_and_restart", "3 Hz 25 deg, stop (a_stop), queue while stopping, then restart", 3000,
             [(0, "queue", (3.0, deg(25), deg(-5))), (900, "stop", None), (1100, "queue", (2.5, deg(15), 0.0)),
              (1700, "queue", (2.5, deg(15), 0.0))]),
            ("apply_now", "apply_gait (the decision at a wrap) right after the first wrap, and mid-cycle", 2000,
             [(0, "queue", (2.0, deg(20), 0.0)), ("wrap1", "apply", (5.0, deg(12), deg(3))),
              (1500, "apply", (1.0, deg(30), 0.0))]),
            ("clamp", "out-of-range and NaN gaits are clamped into act_v1", 1200,
             [(0, "queue", (7.0, deg(40), deg(20))), (600, "apply", (float("nan"), float("nan"), float("nan")))]),
        ]
        out = []
        for name, desc, nsteps, events in scenarios:
            cpg = Cpg(1)
            samples, wraps, evs = [], [], []
            pending = list(events)
            first_wrap = None

            def sample(k):
                st = cpg.state
                samples.append({
                    "step": k, "phi": st["phi"][0].tolist(), "nu": float(st["nu"][0]),
                    "nudot": float(st["nudot"][0]), "r": float(st["r"][0]), "rdot": float(st["rdot"][0]),
                    "b": float(st["b"][0]), "bdot": float(st["bdot"][0]), "theta": cpg.theta()[0].tolist(),
                    "targets": st["targets"][0].tolist(), "pending": bool(cpg.has_queued[0]),
                    "stopping": bool(cpg.stopping[0]),
                })

            for k in range(nsteps + 1):
                for ev in list(pending):
                    at = ev[0]
                    if at == "wrap1":
                        if first_wrap is None or k != first_wrap:
                            continue
                    elif at != k:
                        continue
                    pending.remove(ev)
                    _, op, g = ev
                    if op == "stop":
                        cpg.stop()
                    elif op == "queue":
                        cpg.queue_gait(*g)
                    else:
                        cpg.apply_gait(*g)
                    evs.append({"step": k, "op": op, "gait": None if g is None else [_jnum(v) for v in g]})
                if k % sample_every == 0:
                    sample(k)
                if k == nsteps:
                    break
                if cpg.step()[0]:
                    wraps.append(k + 1)
                    if first_wrap is None:
                        first_wrap = k + 1
            out.append({"name": name, "description": desc, "n_steps": nsteps, "events": evs,
                        "samples": samples, "wraps": wraps})
        return out


def _jnum(v: float):
    """JSON has no NaN: written as the string "nan"."""
    return "nan" if isinstance(v, float) and math.isnan(v) else v
