"""Held-out validation trials on the plant: what `pdfs train all --seeds` chooses a seed by.

A seed's refined policy (float, deterministic: the mean action, clipped, as `evaluate` runs
`policy`) swims `select` trials on the reference plant under each of `select.flows` (default:
the evaluation's flows). The tasks are drawn like the evaluation's (the whole tank stratified
by class when `eval.tasks = "tank"`, else the config's task distribution), but from a stream of
their own, `np_rng(seed + select.seed_offset, "select-tasks")` with the run's own seed (not the
seed being judged): every seed swims the same tasks under the same flow realisations (the
plant seeds are derived from the same base), and none of them is a task of the evaluation
(`np_rng(seed + eval.seed_offset, "eval-tank-tasks")` / `... + eval.seed_offset`), which
stays an unbiased measure of the seed that is kept.

Why not the refinement's own figures: the last round's plant success is the stochastic
policy on the training tasks, and across runs of different settings it did not predict the
deployment (docs/results.md 9: the run with the highest plant success deployed worse than C);
the validation measures what the evaluation measures, on other tasks, so it ranks runs of any
settings alike (on six seeds of one setting both order the seeds about as a held-out draw does).
"""

from __future__ import annotations

import time

import numpy as np

from pdfs_train.config import TASK_CLASSES, TrainConfig
from pdfs_train.envs.task import sample_tasks
from pdfs_train.seeding import np_rng


def flows(cfg: TrainConfig) -> tuple[str, ...]:
    return tuple(cfg.select.flows) or tuple(cfg.eval.flows)


def tasks(cfg: TrainConfig):
    """(TaskConfig, the validation tasks sorted by horizon): the same for every seed of a run."""
    from pdfs_train.evaluate import stratified_tank_tasks

    rng = np_rng(cfg.seed + cfg.select.seed_offset, "select-tasks")
    if cfg.eval.tasks == "tank":
        return stratified_tank_tasks(cfg.task, cfg.select.episodes_per_class, rng)
    tk = sample_tasks(cfg.select.episodes, cfg.task, rng)
    order = np.argsort(tk["horizon"], kind="stable")
    return cfg.task, {k: v[order] for k, v in tk.items()}


def validate(controller, cfg: TrainConfig) -> dict:
    """The controller's validation figures: `success` (all trials, every flow pooled, what the
    choice ranks by), `e_pos_median` (the tie-break), and per flow and per class."""
    from pdfs_train.evaluate import batched_trials

    t0 = time.perf_counter()
    task, tk = tasks(cfg)
    base = cfg.seed + cfg.select.seed_offset
    succ, e_pos, by_flow, by_class = [], [], {}, {}
    for flow in flows(cfg):
        recs = list(batched_trials(controller, task, tk, flow, base, f"select-{flow}-batch"))
        s = np.array([r["success"] for r in recs], float)
        succ.append(s)
        e_pos.append(np.array([r["e_pos"] for r in recs], float))
        by_flow[flow or "still"] = float(s.mean())
        if "task_class" in tk:
            cls = np.array([r["task_class"] for r in recs])
            for i, name in enumerate(TASK_CLASSES):
                by_class.setdefault(name, []).append(s[cls == i])
    s_all, e_all = np.concatenate(succ), np.concatenate(e_pos)
    out = {"success": float(s_all.mean()), "e_pos_median": float(np.median(e_all)), "n": int(len(s_all)),
           "by_flow": by_flow, "wall_s": round(time.perf_counter() - t0, 2)}
    if by_class:
        out["by_class"] = {k: float(np.concatenate(v).mean()) for k, v in by_class.items()}
    return out
