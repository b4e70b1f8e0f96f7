"""Baseline controllers for the comparison: a fixed gait and a PID heading/distance controller.

Both act once per cycle on the obs_v1 observation only (what the board has), like the policy.
They share a speed map u(a0, a1) fitted on the dataset's steady cycles (constant commands for
at least two cycles): least squares on [1, a0, a1, a0^2, a0 a1, a1^2] -> cycle-mean forward
speed (m/s). `SpeedMap.freq_for(u, a1)` inverts it on a grid of a0.

- FixedGait: at trial start picks a0 so that u(a0, a1) = D / T (D, T from the first
  observation: distance to the target and t_left), a1 = `amp`, steering 0; never changes.
- PID: desired yaw rate r_des = kp_h e_h + ki_h int e_h + kd_h de_h (e_h = atan2(tgt_lat,
  tgt_fwd), the bearing of the target), steering a2 = clip(r_des / turn_gain); speed: u_ref = distance / max(t_left, t_min), then
  u_cmd = u_ref + kp_u (u_ref - u_cyc) + ki_u int (u_ref - u_cyc), a0 = SpeedMap inverse.

Extended to the whole tank (`tank=True`, what `eval.tasks = "tank"` uses; the default keeps the
baselines of docs/results.md section 4 as they were):
- FixedGait steers on the circular arc that leaves the start along the heading and passes
  through the target (curvature k = 2 sin b / D, length s = D b / sin b, b the bearing; a
  straight line for b = 0 and nothing to swim for D = 0): speed s / T, yaw rate (s / T) k,
  steering = that yaw rate / turn_gain (clipped); still one gait for the whole trial.
- PID turns to the bearing first: while |e_h| > turn_first (60 deg) it swims at 2 Hz (`TURN_A0`)
  with the steering saturated towards the target, and keeps that turn's side while |e_h| >
  150 deg (a target straight behind would otherwise flip it every cycle); the derivative uses
  the wrapped change of e_h.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


TURN_A0 = -0.5
"""the PID's frequency command while it turns to the bearing (2 Hz)"""


def _features(a0, a1):
    a0, a1 = np.asarray(a0, float), np.asarray(a1, float)
    return np.stack([np.ones_like(a0), a0, a1, a0 * a0, a0 * a1, a1 * a1], -1)


@dataclass
class SpeedMap:
    coef: np.ndarray
    rmse: float
    n: int
    turn_gain: float = -0.7
    """steady yaw rate per unit steering command (rad/s), fitted: r_mean = turn_gain * a2"""

    @classmethod
    def fit(cls, ds) -> "SpeedMap":
        A = ds.action                      # (E, K, 3)
        S = ds.state                       # (E, K+1, S)
        iu = list(ds.state_fields).index("u_mean")
        # steady: the action of cycle k equals the one of k-1 and k-2 (frequency and amplitude)
        same = (np.abs(A[:, 2:, :2] - A[:, 1:-1, :2]).max(-1) < 1e-6) & (np.abs(A[:, 1:-1, :2] - A[:, :-2, :2]).max(-1) < 1e-6)
        straight = np.abs(A[:, 2:, 2]) < 0.2
        sel = same & straight
        a = A[:, 2:][sel]
        u = S[:, 3:, iu][sel]
        if len(u) < 10:
            raise ValueError(f"only {len(u)} steady straight cycles in the dataset; record more episodes")
        X = _features(a[:, 0], a[:, 1])
        coef, *_ = np.linalg.lstsq(X, u, rcond=None)
        rmse = float(np.sqrt(np.mean((X @ coef - u) ** 2)))
        ir = list(ds.state_fields).index("r_mean")
        a_all, r_all = A[:, 2:][same], S[:, 3:, ir][same]
        turn = float(np.dot(a_all[:, 2], r_all) / max(np.dot(a_all[:, 2], a_all[:, 2]), 1e-9))
        if abs(turn) < 1e-3:
            raise ValueError("the dataset shows no response of the yaw rate to steering")
        return cls(coef, rmse, int(len(u)), turn)

    def speed(self, a0, a1) -> np.ndarray:
        return _features(a0, a1) @ self.coef

    def freq_for(self, u, a1) -> np.ndarray:
        """a0 in [-1, 1] whose predicted speed is closest to u (per row)."""
        grid = np.linspace(-1, 1, 81)
        u = np.atleast_1d(np.asarray(u, float))
        a1 = np.broadcast_to(np.asarray(a1, float), u.shape)
        sp = self.speed(grid[None, :].repeat(len(u), 0), a1[:, None].repeat(len(grid), 1))
        return grid[np.argmin(np.abs(sp - u[:, None]), axis=1)]

    def to_dict(self) -> dict:
        return {"coef": self.coef.tolist(), "rmse": self.rmse, "n": self.n, "turn_gain": self.turn_gain,
                "features": ["1", "a0", "a1", "a0^2", "a0*a1", "a1^2"]}


class FixedGait:
    name = "fixed_gait"

    def __init__(self, speed_map: SpeedMap, amp: float = 0.0, tank: bool = False):
        self.sm, self.amp, self.tank = speed_map, amp, tank
        self.a = None

    def reset(self, n: int) -> None:
        self.a = np.zeros((n, 3))
        self.started = np.zeros(n, bool)

    def __call__(self, obs: np.ndarray, new: np.ndarray) -> np.ndarray:
        """obs (N, 12); new (N,) marks the first decision of a trial."""
        if new.any():
            i = np.nonzero(new)[0]
            dist = np.hypot(obs[i, 0], obs[i, 1])
            T = np.maximum(obs[i, 5], 0.5)
            steer = np.zeros(len(i))
            if self.tank:
                b = np.arctan2(obs[i, 1], obs[i, 0])
                sb = np.sin(b)
                straight = np.abs(sb) < 1e-6
                k = np.where(dist > 1e-3, 2.0 * sb / np.maximum(dist, 1e-3), 0.0)
                dist = np.where(straight, dist, dist * b / np.where(straight, 1.0, sb))
                steer = np.clip(dist / T * k / self.sm.turn_gain, -1.0, 1.0)
            self.a[i, 0] = self.sm.freq_for(dist / T, self.amp)
            self.a[i, 1] = self.amp
            self.a[i, 2] = steer
        return self.a.copy()


class PID:
    name = "pid"

    def __init__(self, speed_map: SpeedMap, amp: float = 0.0, kp_h: float = 1.0, ki_h: float = 0.1,
                 kd_h: float = 0.1, kp_u: float = 0.5, ki_u: float = 0.2, t_min: float = 1.0, tank: bool = False,
                 turn_first_deg: float = 60.0, keep_side_deg: float = 150.0):
        self.sm, self.amp, self.tank = speed_map, amp, tank
        self.turn_first, self.keep_side = np.radians(turn_first_deg), np.radians(keep_side_deg)
        self.kp_h, self.ki_h, self.kd_h, self.kp_u, self.ki_u, self.t_min = kp_h, ki_h, kd_h, kp_u, ki_u, t_min

    def reset(self, n: int) -> None:
        self.ih = np.zeros(n); self.eh_prev = np.zeros(n); self.iu = np.zeros(n); self.side = np.zeros(n)

    def __call__(self, obs: np.ndarray, new: np.ndarray) -> np.ndarray:
        fwd, lat, u, t_left, t_cyc = obs[:, 0], obs[:, 1], obs[:, 2], obs[:, 5], obs[:, 10]
        self.ih[new] = 0.0; self.eh_prev[new] = 0.0; self.iu[new] = 0.0; self.side[new] = 0.0
        eh = np.arctan2(lat, fwd)
        dt = np.where(t_cyc > 0, t_cyc, 0.0)
        self.ih = np.clip(self.ih + eh * dt, -1.0, 1.0)
        de = (eh - self.eh_prev + np.pi) % (2 * np.pi) - np.pi if self.tank else eh - self.eh_prev
        deh = np.where(dt > 0, de / np.maximum(dt, 1e-3), 0.0)
        self.eh_prev = eh
        steer = np.clip((self.kp_h * eh + self.ki_h * self.ih + self.kd_h * deh) / self.sm.turn_gain, -1, 1)
        dist = np.hypot(fwd, lat) * np.cos(np.clip(eh, -np.pi / 2, np.pi / 2))
        u_ref = np.maximum(dist, 0.0) / np.maximum(t_left, self.t_min)
        err = np.where(new, 0.0, u_ref - u)
        self.iu = np.clip(self.iu + err * dt, -0.2, 0.2)
        u_cmd = u_ref + self.kp_u * err + self.ki_u * self.iu
        a0 = self.sm.freq_for(u_cmd, self.amp)
        if self.tank:
            turning = np.abs(eh) > self.turn_first
            keep = (np.abs(eh) > self.keep_side) & (self.side != 0)
            self.side = np.where(turning, np.where(keep, self.side, np.sign(eh)), 0.0)
            full = np.clip(self.side * 10.0 / self.sm.turn_gain, -1.0, 1.0)
            steer = np.where(turning, full, steer)
            a0 = np.where(turning, TURN_A0, a0)
            self.iu = np.where(turning, 0.0, self.iu)
        return np.stack([a0, np.full_like(a0, self.amp), steer], 1)
