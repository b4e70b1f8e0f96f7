"""The whole-tank task distribution (`task.distribution = "tank"`, config.TankConfig): task
classes, the draw, and where the fish is in the tank.

A draw, per task: the class (by `class_weights`, or given), the target's bearing b from the
start heading and its distance D (trial frame: x ahead, y to the left), the horizon T, and the
start pose in the tank frame (x0, y0, yaw0; origin at the tank's centre), such that the start
and the target both lie at least `margin` inside the walls:

- ahead |b| <= 45 deg, beside 45 < |b| <= 135 deg, behind 135 < |b| <= 180 deg: b uniform in
  the class's range (either side), D ~ U(dist_near, dist_max), T ~ U over
  [max(horizon_min, D / v_hi + |b| / turn_rate), min(horizon_max, D / v_lo)] (v_lo, v_hi =
  task.feasible_speed; the upper bound is raised to the lower where they cross);
- near_slow: b ~ U(-180, 180) deg, D ~ U(near_min, dist_near), T ~ U(max(horizon_min,
  |b| / turn_rate), horizon_max): mean speeds needed of 0.002-0.1 m/s, below the slowest
  cruise (docs/plant.md), so the fish must arrive slowly or wait;
- station: D = 0 (the target is the start position), T ~ U(horizon_min, horizon_max).

With `tank.ahead_tasks_share` > 0 (training only), each task is then replaced with that
probability by a draw of the `ahead` distribution (section 4's tasks), class `ahead`.

The start heading yaw0 ~ U(-pi, pi); the start position is uniform over the positions where
both the start and the target are inside the margins (an interval per axis); a heading for
which none exists is drawn again. All draws come from the generator passed in (one seeding
path: `np_rng(seed, purpose)`), in a fixed order, so the same seed gives the same tasks.

The episode ends as "left the tank" when the fish's position crosses a wall (`outside`); the
flows (pdfs_plant.flow) stay in the trial frame (an inflow is head-on for the start heading).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from pdfs_train.config import TASK_CLASSES, TaskConfig

CLASS_INDEX = {c: i for i, c in enumerate(TASK_CLASSES)}
_BEARING = {"ahead": (0.0, math.pi / 4), "beside": (math.pi / 4, 3 * math.pi / 4),
            "behind": (3 * math.pi / 4, math.pi)}
MAX_REDRAWS = 64


def class_probabilities(cfg: TaskConfig) -> np.ndarray:
    w = np.array([float(cfg.tank.class_weights.get(c, 0.0)) for c in TASK_CLASSES])
    return w / w.sum()


def sample_tank_tasks(n: int, cfg: TaskConfig, rng: np.random.Generator, classes=None) -> dict[str, np.ndarray]:
    """n tasks: target_x, target_y (trial frame, m), horizon (s), task_class (int, index into
    TASK_CLASSES), start (n, 3) tank-frame start pose. classes: optional (n,) class indices
    (an evaluation's stratified draw); otherwise drawn by the class weights."""
    k = cfg.tank
    if classes is None:
        cls = rng.choice(len(TASK_CLASSES), size=n, p=class_probabilities(cfg))
    else:
        cls = np.asarray(classes, dtype=np.int64).reshape(-1)
        if len(cls) != n or cls.min(initial=0) < 0 or cls.max(initial=0) >= len(TASK_CLASSES):
            raise ValueError(f"classes must be {n} indices into {TASK_CLASSES}")
    u = rng.uniform(0.0, 1.0, size=(4, n))          # bearing, side, distance, horizon: fixed order
    side = np.where(u[1] < 0.5, -1.0, 1.0)
    b = np.zeros(n)
    D = np.zeros(n)
    v_lo, v_hi = cfg.feasible_speed
    lo_T = np.full(n, k.horizon_min)
    hi_T = np.full(n, k.horizon_max)
    for name, (b0, b1) in _BEARING.items():
        m = cls == CLASS_INDEX[name]
        b[m] = side[m] * (b0 + (b1 - b0) * u[0, m])
        D[m] = k.dist_near + (k.dist_max - k.dist_near) * u[2, m]
        lo_T[m] = np.maximum(k.horizon_min, D[m] / v_hi + np.abs(b[m]) / k.turn_rate)
        hi_T[m] = np.minimum(k.horizon_max, D[m] / v_lo)
    m = cls == CLASS_INDEX["near_slow"]
    b[m] = math.pi * (2 * u[0, m] - 1)
    D[m] = k.near_min + (k.dist_near - k.near_min) * u[2, m]
    lo_T[m] = np.maximum(k.horizon_min, np.abs(b[m]) / k.turn_rate)
    hi_T = np.maximum(hi_T, lo_T)
    T = lo_T + (hi_T - lo_T) * u[3]
    tx, ty = D * np.cos(b), D * np.sin(b)
    if classes is None and k.ahead_tasks_share > 0:
        tx, ty, T, cls = _mix_ahead_tasks(tx, ty, T, cls, cfg, rng)
    start = _start_poses(tx, ty, cfg, rng)
    return {"target_x": tx, "target_y": ty, "horizon": T, "task_class": cls, "start": start}


def _mix_ahead_tasks(tx, ty, T, cls, cfg: TaskConfig, rng: np.random.Generator):
    """Replace a share (`tank.ahead_tasks_share`, each draw independently) of the tasks by
    draws of the `ahead` distribution (envs/task.py's `sample_tasks`: section 4's tasks),
    counted as class `ahead`. Draws n uniforms for the choice, then n `ahead` tasks whatever
    the share, so the rest of the draw does not depend on which tasks were chosen."""
    from pdfs_train.envs.task import sample_tasks

    pick = rng.uniform(0.0, 1.0, len(tx)) < cfg.tank.ahead_tasks_share
    ahead = sample_tasks(len(tx), replace(cfg, distribution="ahead"), rng)
    return (np.where(pick, ahead["target_x"], tx), np.where(pick, ahead["target_y"], ty),
            np.where(pick, ahead["horizon"], T), np.where(pick, CLASS_INDEX["ahead"], cls))


def _start_poses(tx, ty, cfg: TaskConfig, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) tank-frame start poses with the start and the target inside the margins."""
    n = len(tx)
    half = np.array(cfg.tank.size, float) / 2 - cfg.tank.margin      # the inner half-extents
    out = np.zeros((n, 3))
    todo = np.arange(n)
    for _ in range(MAX_REDRAWS):
        if not len(todo):
            return out
        yaw = rng.uniform(-math.pi, math.pi, len(todo))
        pos = rng.uniform(0.0, 1.0, (len(todo), 2))
        c, s = np.cos(yaw), np.sin(yaw)
        off = np.stack([c * tx[todo] - s * ty[todo], s * tx[todo] + c * ty[todo]], 1)   # target - start, tank frame
        lo = np.maximum(-half, -half - off)
        hi = np.minimum(half, half - off)
        ok = (hi >= lo).all(1)
        xy = lo + (hi - lo) * pos
        out[todo[ok], 0:2] = xy[ok]
        out[todo[ok], 2] = yaw[ok]
        todo = todo[~ok]
    raise ValueError(f"{len(todo)} tank tasks found no start pose in {MAX_REDRAWS} headings; "
                     f"make task.tank.size larger or dist_max smaller")


def to_tank(pos_sim: np.ndarray, sim0: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Positions (n, 2) in the plant's frame -> the tank frame, given each fish's plant pose at
    its trial start sim0 (n, 3) and its tank start pose start (n, 3)."""
    d = pos_sim - sim0[:, :2]
    a = start[:, 2] - sim0[:, 2]
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], 1) + start[:, :2]


def outside(pos_tank: np.ndarray, cfg: TaskConfig) -> np.ndarray:
    """(n,) bool: the tank-frame position lies beyond a wall (not the margin: the walls)."""
    half = np.array(cfg.tank.size, float) / 2
    return (np.abs(pos_tank) > half).any(1)
