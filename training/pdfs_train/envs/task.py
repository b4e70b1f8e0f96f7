"""The time-constrained point-to-point task and its reward (paper eq. 11), shared by the
surrogate and the plant environments.

Task draw (trial frame: start pose at the origin, heading +x): distance d ~ U(dist_min,
dist_max) ahead, lateral offset ~ U(-lateral_max, lateral_max) (to the left positive), horizon
T ~ U over [max(horizon_min, D / v_hi), min(horizon_max, D / v_lo)] with D the straight-line
distance and (v_lo, v_hi) = task.feasible_speed: only horizons the fish can meet by swimming
at a speed it has are drawn. That is `task.distribution = "ahead"` (the shipped policy's
tasks); `"tank"` draws over the whole tank instead (envs/tank_tasks.py).

Reward per cycle (decision k -> k+1), r = alpha r_goal - beta c_eff:
- r_goal = (D_k - D_k+1) / D_ref (progress towards the target, D the true distance, D_ref =
  max(D_0, d_ref_min): D_0 for every `ahead` task, and never 0 when holding station), and at
  the horizon additionally + terminal_bonus * max(0, 1 - e_pos / (2 success_radius))
  - terminal_error_weight * e_pos / D_ref, with e_pos the distance at exactly T (the pose
  interpolated linearly inside the last cycle). An episode that leaves the tank (whole-tank
  tasks) ends there, terminal, with the same terminal terms at its distance then, less
  `tank.wall_penalty`.
- c_eff = P / (m g max(U, u_min)), P the cycle-mean electrical power, U the cycle-mean forward
  speed; clipped to ceff_max. u_min guards the division for a slow, stalled or backing fish.
"""

from __future__ import annotations

import numpy as np

from pdfs_train.config import TaskConfig


def horizon_bounds(dist, cfg: TaskConfig):
    lo_v, hi_v = cfg.feasible_speed
    lo = np.maximum(cfg.horizon_min, dist / hi_v)
    hi = np.minimum(cfg.horizon_max, dist / lo_v)
    return lo, np.maximum(hi, lo)


def sample_tasks(n: int, cfg: TaskConfig, rng: np.random.Generator, classes=None) -> dict[str, np.ndarray]:
    """n tasks: target_x, target_y (trial frame, m), horizon (s); for the whole tank
    (`cfg.distribution == "tank"`, envs/tank_tasks.py) also task_class and the tank-frame
    start pose (classes: optional given class indices)."""
    if cfg.distribution == "tank":
        from pdfs_train.envs.tank_tasks import sample_tank_tasks

        return sample_tank_tasks(n, cfg, rng, classes)
    if classes is not None:
        raise ValueError("task classes exist only for task.distribution = 'tank'")
    d = rng.uniform(cfg.dist_min, cfg.dist_max, n)
    lat = rng.uniform(-cfg.lateral_max, cfg.lateral_max, n) if cfg.lateral_max > 0 else np.zeros(n)
    D = np.hypot(d, lat)
    lo, hi = horizon_bounds(D, cfg)
    T = lo + (hi - lo) * rng.uniform(0.0, 1.0, n)
    return {"target_x": d, "target_y": lat, "horizon": T}


def d_ref(d0, cfg: TaskConfig, xp=np):
    """The distance the progress and the terminal error are divided by: max(D_0, d_ref_min)."""
    return xp.clamp(d0, min=cfg.d_ref_min) if xp is not np else np.maximum(d0, cfg.d_ref_min)


def c_eff(p_mean, u_mean, cfg: TaskConfig, xp=np):
    u = xp.maximum(u_mean, xp.full_like(u_mean, cfg.u_min)) if xp is not np else np.maximum(u_mean, cfg.u_min)
    c = p_mean / (cfg.mass_kg * cfg.g * u)
    return xp.clamp(c, 0.0, cfg.ceff_max) if xp is not np else np.clip(c, 0.0, cfg.ceff_max)


def terminal_goal(e_pos, d0, cfg: TaskConfig, xp=np):
    bonus = 1.0 - e_pos / (2.0 * cfg.success_radius)
    bonus = xp.clamp(bonus, min=0.0) if xp is not np else np.maximum(bonus, 0.0)
    return cfg.terminal_bonus * bonus - cfg.terminal_error_weight * e_pos / d0


def gait_change(a, a_prev):
    """(a0_t - a0_t-1)^2 + (a1_t - a1_t-1)^2 per row (NumPy or torch): what
    task.gait_change_penalty weighs."""
    d = a[:, :2] - a_prev[:, :2]
    return (d * d).sum(1)
