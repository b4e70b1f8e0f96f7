"""The tasks a policy was trained for, as its manifest carries them (`trained_tasks`), and the
check `pdfs trial` makes against them.

The exporter writes `from_task_config(config["task"])` into manifest.json; `pdfs trial` finds
the manifest whose policy hash is the board's (pdfs_host.policy_registry) and warns, in one
line, when the trial's target or horizon lies outside these ranges: the policy has not seen
such a task, and its e_pos there is not what docs/results.md reports. The ranges are those of
the training's task distribution (training/pdfs_train/config.py `TaskConfig`): targets
`dist_min_m`..`dist_max_m` ahead of the start (trial frame +x), within `lateral_max_m` to
either side, horizons `horizon_min_s`..`horizon_max_s`, and a mean speed needed (straight-line
distance / horizon) in `speed_min_m_s`..`speed_max_m_s`.

A policy trained on the whole tank (`task.distribution = "tank"`, TankConfig) carries
`distribution: "tank"` and: targets at any bearing up to `dist_max_m` away (`dist_min_m` 0,
`lateral_max_m` = `dist_max_m`), its horizons, mean speeds from 0 (holding station) to the top
of the feasible speeds; `outside` then checks the distance, not the side.
"""

from __future__ import annotations

import math

KEYS = ("dist_min_m", "dist_max_m", "lateral_max_m", "horizon_min_s", "horizon_max_s",
        "speed_min_m_s", "speed_max_m_s")


def from_task_config(task: dict) -> dict:
    """The manifest's `trained_tasks` from a training config's `task` table (TaskConfig as a
    plain dict); ValueError naming the key when one is missing."""
    if task.get("distribution", "ahead") == "tank":
        try:
            k, (_, hi) = task["tank"], task["feasible_speed"]
            out = {"dist_min_m": 0.0, "dist_max_m": k["dist_max"], "lateral_max_m": k["dist_max"],
                   "horizon_min_s": k["horizon_min"], "horizon_max_s": k["horizon_max"],
                   "speed_min_m_s": 0.0, "speed_max_m_s": hi}
        except KeyError as exc:
            raise ValueError(f"the training config's task table has no {exc.args[0]!r}") from None
        return {"distribution": "tank", **{k: float(v) for k, v in out.items()}}
    try:
        lo, hi = task["feasible_speed"]
        out = {"dist_min_m": task["dist_min"], "dist_max_m": task["dist_max"], "lateral_max_m": task["lateral_max"],
               "horizon_min_s": task["horizon_min"], "horizon_max_s": task["horizon_max"],
               "speed_min_m_s": lo, "speed_max_m_s": hi}
    except KeyError as exc:
        raise ValueError(f"the training config's task table has no {exc.args[0]!r}") from None
    return {k: float(v) for k, v in out.items()}


def outside(target_xy: tuple[float, float], horizon_s: float, tasks: dict) -> list[str]:
    """What about this trial lies outside `tasks` (a manifest's `trained_tasks`), one phrase
    each; [] when it is inside (or when `tasks` lacks a key: nothing to say)."""
    if not all(k in tasks for k in KEYS):
        return []
    x, y = float(target_xy[0]), float(target_xy[1])
    t = tasks
    out = []
    if t.get("distribution") == "tank":
        d = math.hypot(x, y)
        if d > t["dist_max_m"]:
            out.append(f"the target is {d:g} m away (trained: within {t['dist_max_m']:g} m)")
        if not t["horizon_min_s"] <= horizon_s <= t["horizon_max_s"]:
            out.append(f"the horizon is {horizon_s:g} s (trained: {t['horizon_min_s']:g}-{t['horizon_max_s']:g} s)")
        if horizon_s > 0 and d / horizon_s > t["speed_max_m_s"]:
            out.append(f"it needs a mean speed of {d / horizon_s:.3f} m/s (trained: up to {t['speed_max_m_s']:g} m/s)")
        return out
    if not t["dist_min_m"] <= x <= t["dist_max_m"]:
        out.append(f"the target is {x:g} m ahead (trained: {t['dist_min_m']:g}-{t['dist_max_m']:g} m)")
    if abs(y) > t["lateral_max_m"]:
        out.append(f"{abs(y):g} m to the side (trained: within {t['lateral_max_m']:g} m)")
    if not t["horizon_min_s"] <= horizon_s <= t["horizon_max_s"]:
        out.append(f"the horizon is {horizon_s:g} s (trained: {t['horizon_min_s']:g}-{t['horizon_max_s']:g} s)")
    if horizon_s > 0:
        v = math.hypot(x, y) / horizon_s
        if not t["speed_min_m_s"] <= v <= t["speed_max_m_s"]:
            out.append(f"it needs a mean speed of {v:.3f} m/s (trained: {t['speed_min_m_s']:g}-"
                       f"{t['speed_max_m_s']:g} m/s)")
    return out
