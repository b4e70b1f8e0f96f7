"""Environments: obs_v1 features, the task and reward, the surrogate and plant vector envs,
and their single-fish faces registered with Gymnasium on import (`pdfs/FishPlant-v0`,
`pdfs/FishSurrogate-v0`: pdfs_train.envs.single).

`rollout_observations(policy, n, seed)` is what the exporter calibrates the int8 model on:
raw obs_v1 rows from trials of `policy` on the reference plant (still water; the task
distribution of `task`, a TaskConfig or its plain dict, default the default TaskConfig).
"""

from __future__ import annotations

from pdfs_train.envs.single import register as _register_gymnasium_envs

_register_gymnasium_envs()


def rollout_observations(policy, n: int, seed: int, num_envs: int = 64, task=None):
    """n raw observations [n, 12] float32 from plant trials driven by policy (a callable
    raw obs [B, 12] -> action [B, 3]); task: a TaskConfig or a checkpoint's `config["task"]`
    (plain dict). A whole-tank one (`distribution = "tank"`) gives whole-tank trials; anything
    else the default TaskConfig, as before (so every earlier export calibrates as it did).
    Always still water on the shipped plant."""
    import dataclasses

    import numpy as np

    from pdfs_train.config import TaskConfig, TrainConfig
    from pdfs_train.envs.plant_env import PlantVecEnv

    if n < 1:
        raise ValueError(f"need at least one observation, got n={n}")
    if isinstance(task, dict):
        task = TrainConfig.from_dict({"task": task}).task if task.get("distribution") == "tank" else None
    if task is None or task.distribution != "tank":
        task = TaskConfig()
    task = dataclasses.replace(task, flow="", plant_file="")
    env = PlantVecEnv(min(num_envs, n), task, seed=seed)
    obs, _ = env.reset()
    rows = [obs]
    got = len(obs)
    while got < n:
        obs, *_ = env.step(np.clip(np.asarray(policy(obs.astype(np.float32)), np.float64), -1, 1))
        rows.append(obs)
        got += len(obs)
    return np.concatenate(rows)[:n].astype(np.float32)
