"""ShardedPlantVecEnv: the refinement's plant fish as `shards` independent PlantVecEnvs that
can be stepped on several workers, each fish's episodes bitwise the same on any number of them.

The fish of one PlantVecEnv share random streams (the sensor models', the task sampler's), so
they cannot be split without changing them. A shard is a PlantVecEnv of its own with its own
seed (`derive_seed(seed, "plant-shard-J")`) and its fish's flows (fish i of the whole env gets
flows[i % len(flows)], as in PlantVecEnv), so what each fish does depends on the number of
shards (a config field, `refine.plant_shards`), never on the number of workers. The shards go
to at most `pool.workers` hosts (`pdfs_train.workers`: in this process, or Ray actors), a
contiguous run of shards each; the driver gathers observations, rewards and finished
episodes in shard order every step.
"""

from __future__ import annotations

import numpy as np
import torch

from pdfs_train.config import TaskConfig
from pdfs_train.seeding import derive_seed


class PlantShards:
    """Some shards, in one process (a Ray actor or the driver itself)."""

    def __init__(self, specs: list[tuple[int, TaskConfig, int, list[str] | str | None]]):
        from pdfs_train.envs.plant_env import PlantVecEnv

        self.envs = [PlantVecEnv(n, task, seed=seed, flow=flow) for n, task, seed, flow in specs]

    def reset(self) -> list[np.ndarray]:
        return [e.reset()[0] for e in self.envs]

    def step(self, actions: list[np.ndarray]) -> list[tuple]:
        out = []
        for e, a in zip(self.envs, actions):
            obs, rew, term, trunc, info = e.step(a)
            out.append((obs, rew, term, trunc, info["final_obs"], e.pop_episodes()))
        return out


def shard_sizes(n: int, shards: int) -> list[int]:
    base, extra = divmod(n, shards)
    return [base + (1 if j < extra else 0) for j in range(shards)]


class ShardedPlantVecEnv:
    def __init__(self, num_envs: int, task: TaskConfig, seed: int, flow: list[str] | None, shards: int, pool=None):
        from pdfs_train.workers import SerialPool

        if not 1 <= shards <= num_envs:
            raise ValueError(f"plant shards must be in [1, {num_envs}], got {shards}")
        self.num_envs = int(num_envs)
        self.pool = pool or SerialPool()
        sizes = shard_sizes(self.num_envs, shards)
        specs, i0 = [], 0
        for j, m in enumerate(sizes):
            fl = None if flow is None else [flow[i % len(flow)] for i in range(i0, i0 + m)]
            specs.append((m, task, derive_seed(seed, f"plant-shard-{j}"), fl))
            i0 += m
        n_hosts = min(shards, self.pool.workers)
        per_host = shard_sizes(shards, n_hosts)
        self._host_specs, j = [], 0
        for k in per_host:
            self._host_specs.append(specs[j:j + k])
            j += k
        self._sizes = sizes
        self._hosts = self.pool.hosts(PlantShards, [(s,) for s in self._host_specs])
        self.episodes: list[dict] = []

    def reset_tensor(self) -> torch.Tensor:
        per_host = self.pool.call(self._hosts, "reset", [() for _ in self._hosts])
        return torch.as_tensor(np.concatenate([o for h in per_host for o in h]))

    def step_tensor(self, a: torch.Tensor):
        a = a.numpy()
        bounds = np.cumsum([0] + self._sizes)
        args, j = [], 0
        for specs in self._host_specs:
            args.append(([a[bounds[j + k]:bounds[j + k + 1]] for k in range(len(specs))],))
            j += len(specs)
        res = [r for h in self.pool.call(self._hosts, "step", args) for r in h]
        obs, rew, term, trunc, final = (np.concatenate([r[i] for r in res]) for i in range(5))
        for r in res:
            self.episodes.extend(r[5])
        return (torch.as_tensor(obs), torch.as_tensor(rew), torch.as_tensor(term), torch.as_tensor(trunc),
                torch.as_tensor(final))

    def pop_episodes(self) -> list[dict]:
        out, self.episodes = self.episodes, []
        return out

    def close(self) -> None:
        self.pool.release(self._hosts)
        self._hosts = []
