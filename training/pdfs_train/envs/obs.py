"""Observation spec `obs_v1` (docs/contracts.md section 5; names and ranges in
pdfs_core.spec.obs_v1), the formulas the firmware's
`firmware/src/core/obs.c` computes, for NumPy arrays (plant environment) and torch tensors
(surrogate environment) alike. Every function is elementwise over a leading batch axis.

A *fix* is a tracker pose (x, y, yaw) with the board time at which it was received. At a
decision the board uses `p_fix` (the latest fix) and `p_prev` (the fix that was latest at the
previous decision), the 100 Hz sums of gyro z and electrical power since the previous decision,
the target (tank frame), the horizon and the trial start time.
"""

from __future__ import annotations

import numpy as np

from pdfs_core.spec.obs_v1 import FIX_AGE_MAX, OBS_DIM, SPEC_ID  # noqa: F401
from pdfs_core.spec.obs_v1 import NAMES as OBS_NAMES  # noqa: F401


def _xp(x):
    if isinstance(x, np.ndarray) or np.isscalar(x):
        return np
    import torch

    return torch


def target_body(tx, ty, fx, fy, fyaw):
    """Target offset in the body frame of the fix: (forward, left), m (features 0, 1)."""
    xp = _xp(fx)
    dx, dy = tx - fx, ty - fy
    c, s = xp.cos(fyaw), xp.sin(fyaw)
    return dx * c + dy * s, -dx * s + dy * c


def fix_velocity(fx, fy, fyaw, px, py, t_recv, t_recv_prev, new_fix):
    """(u_cyc, v_cyc) m/s (features 2, 3): (p_fix - p_prev) over their receive-time
    difference, rotated into the body frame by p_fix.yaw; 0 where there is no new fix
    (new_fix false or a non-positive time difference)."""
    xp = _xp(fx)
    dt = t_recv - t_recv_prev
    ok = new_fix & (dt > 0)
    safe = xp.where(ok, dt, xp.ones_like(dt))
    vx, vy = (fx - px) / safe, (fy - py) / safe
    c, s = xp.cos(fyaw), xp.sin(fyaw)
    u = vx * c + vy * s
    v = -vx * s + vy * c
    zero = xp.zeros_like(u)
    return xp.where(ok, u, zero), xp.where(ok, v, zero)


def cycle_mean(total, count):
    """Mean of the 100 Hz samples since the previous decision; 0 if there were none
    (features 4 and 6)."""
    xp = _xp(total)
    return xp.where(count > 0, total / xp.where(count > 0, count, xp.ones_like(count)), xp.zeros_like(total))


def time_left(horizon, elapsed):
    """max(0, horizon - (t - t_start)) (feature 5)."""
    xp = _xp(horizon)
    d = horizon - elapsed
    return xp.where(d > 0, d, xp.zeros_like(d))


def fix_age(t, t_recv, have_fix):
    """min(2, t - t_receive(p_fix)); 2 when there is no fix yet (feature 11)."""
    xp = _xp(t)
    age = t - t_recv
    age = xp.where(age < FIX_AGE_MAX, age, xp.full_like(age, FIX_AGE_MAX))
    return xp.where(have_fix, age, xp.full_like(age, FIX_AGE_MAX))


def assemble(tgt_fwd, tgt_lat, u, v, r, t_left, p, a_prev, t_cyc, age):
    """The 12 features in obs_v1 order, float32, shaped (N, 12). a_prev is (N, 3)."""
    xp = _xp(tgt_fwd)
    cols = [tgt_fwd, tgt_lat, u, v, r, t_left, p, a_prev[:, 0], a_prev[:, 1], a_prev[:, 2], t_cyc, age]
    if xp is np:
        return np.stack(cols, 1).astype(np.float32)
    return xp.stack(cols, 1).float()


class ObsV1Board:
    """The board's bookkeeping for obs_v1, for N fish (NumPy): feed it tracker fixes as they
    are received, 100 Hz IMU/power samples, and ask for the observation at each decision."""

    def __init__(self, n: int):
        self.n = n
        self.reset(np.arange(n), np.zeros((n, 2)), np.zeros(n), np.zeros(n))

    def reset(self, idx, target_xy, horizon, t_start) -> None:
        """Trial start for fish idx: target (tank frame), horizon s, start board time s."""
        idx = np.asarray(idx)
        if not hasattr(self, "fix"):
            n = self.n
            self.fix = np.zeros((n, 3)); self.fix_t = np.zeros(n); self.have_fix = np.zeros(n, bool)
            self.prev = np.zeros((n, 3)); self.prev_t = np.zeros(n); self.prev_have = np.zeros(n, bool)
            self.gyro_sum = np.zeros(n); self.power_sum = np.zeros(n); self.count = np.zeros(n)
            self.target = np.zeros((n, 2)); self.horizon = np.zeros(n); self.t_start = np.zeros(n)
            self.t_dec = np.zeros(n); self.a_prev = np.zeros((n, 3)); self.first = np.ones(n, bool)
        self.target[idx] = target_xy
        self.horizon[idx] = horizon
        self.t_start[idx] = t_start
        self.t_dec[idx] = t_start
        self.a_prev[idx] = 0.0
        self.first[idx] = True
        self.gyro_sum[idx] = 0.0; self.power_sum[idx] = 0.0; self.count[idx] = 0.0
        # a fix received before the trial stays the latest fix (the board keeps it)
        self.prev[idx] = self.fix[idx]; self.prev_t[idx] = self.fix_t[idx]; self.prev_have[idx] = self.have_fix[idx]

    def on_fix(self, i: int, t_recv: float, x: float, y: float, yaw: float) -> None:
        self.fix[i] = (x, y, yaw)
        self.fix_t[i] = t_recv
        self.have_fix[i] = True

    def on_sample(self, gyro_z: np.ndarray, power_w: np.ndarray, mask: np.ndarray | None = None) -> None:
        """One 100 Hz sample for every fish (or those in mask)."""
        if mask is None:
            self.gyro_sum += gyro_z; self.power_sum += power_w; self.count += 1
        else:
            self.gyro_sum[mask] += gyro_z[mask]; self.power_sum[mask] += power_w[mask]; self.count[mask] += 1

    def decide(self, t: np.ndarray, idx=None) -> np.ndarray:
        """The observation at a decision at board time t (N,) for fish idx (default all), and
        the reset of the accumulators; the caller then calls `set_action`."""
        idx = np.arange(self.n) if idx is None else np.asarray(idx)
        t = np.asarray(t, np.float64)
        f, ft, hf = self.fix[idx], self.fix_t[idx], self.have_fix[idx]
        fwd, lat = target_body(self.target[idx, 0], self.target[idx, 1], f[:, 0], f[:, 1], f[:, 2])
        fwd = np.where(hf, fwd, 0.0); lat = np.where(hf, lat, 0.0)
        new_fix = hf & self.prev_have[idx] & (ft != self.prev_t[idx]) & ~self.first[idx]
        u, v = fix_velocity(f[:, 0], f[:, 1], f[:, 2], self.prev[idx, 0], self.prev[idx, 1], ft, self.prev_t[idx], new_fix)
        first = self.first[idx]
        r = np.where(first, 0.0, cycle_mean(self.gyro_sum[idx], self.count[idx]))
        p = np.where(first, 0.0, cycle_mean(self.power_sum[idx], self.count[idx]))
        tl = time_left(self.horizon[idx], t - self.t_start[idx])
        tc = np.where(first, 0.0, t - self.t_dec[idx])
        age = fix_age(t, ft, hf)
        obs = assemble(fwd, lat, u, v, r, tl, p, self.a_prev[idx], tc, age)
        # decision bookkeeping
        self.prev[idx] = f; self.prev_t[idx] = ft; self.prev_have[idx] = hf
        self.gyro_sum[idx] = 0.0; self.power_sum[idx] = 0.0; self.count[idx] = 0.0
        self.t_dec[idx] = t
        self.first[idx] = False
        return obs

    def set_action(self, a: np.ndarray, idx=None) -> None:
        idx = np.arange(self.n) if idx is None else np.asarray(idx)
        self.a_prev[idx] = np.clip(a, -1.0, 1.0)
