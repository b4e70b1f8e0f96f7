"""The two environments as single-fish `gymnasium.Env`s, registered with Gymnasium on
`import pdfs_train.envs`, so an RL user can try their own algorithm on them:

    import gymnasium, pdfs_train.envs
    env = gymnasium.make("pdfs/FishPlant-v0")                                  # reference plant
    env = gymnasium.make("pdfs/FishSurrogate-v0", surrogate="runs/x/surrogate.pt")

(or without the import: `gymnasium.make("pdfs_train.envs:pdfs/FishPlant-v0")`). Each is one
fish of the vector environment the PPO loop uses (`PlantVecEnv`, `SurrogateVecEnv`, num_envs
1): the same task, reward, obs_v1 observation (12 raw features) and act_v1 action in
[-1, 1]^3, one step per CPG cycle. At the end of an episode `step` returns the episode's last
observation (the vector environment has already begun the next one, which `reset` then
starts afresh). `reset(seed=s)` reseeds the environment's own streams (pdfs_core.seeding).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from pdfs_core.errors import PdfsError

PLANT_ID = "pdfs/FishPlant-v0"
SURROGATE_ID = "pdfs/FishSurrogate-v0"


class _OneFish(gym.Env):
    """One sub-environment of a vector environment with same-step autoreset."""

    metadata = {"render_modes": []}

    def _attach(self, vec, seed: int) -> None:
        self._vec = vec
        self._seed0 = int(seed)
        self.observation_space = vec.single_observation_space
        self.action_space = vec.single_action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, _ = self._vec.reset(seed=seed)
        return np.asarray(obs[0], np.float32), {}

    def step(self, action):
        a = np.asarray(action, np.float32).reshape(1, -1)
        obs, rew, term, trunc, info = self._vec.step(a)
        done = bool(term[0] or trunc[0])
        last = info["final_obs"][0] if done else obs[0]
        out = {}
        if done:
            episodes = self._vec.pop_episodes()
            if episodes:
                out["episode"] = episodes[-1]
        return np.asarray(last, np.float32), float(rew[0]), bool(term[0]), bool(trunc[0]), out


class FishPlantEnv(_OneFish):
    """One fish on the reference plant (MuJoCo): PlantVecEnv with one environment.

    task: a TaskConfig (default: the default task); flow: a FlowSpec string ("" or None: the
    task's); seed: the environment's seed until `reset(seed=...)` gives another."""

    def __init__(self, task=None, flow: str | None = None, seed: int = 0, params=None):
        from pdfs_train.config import TaskConfig
        from pdfs_train.envs.plant_env import PlantVecEnv

        self._attach(PlantVecEnv(1, task or TaskConfig(), seed=seed, flow=flow, params=params), seed)


class FishSurrogateEnv(_OneFish):
    """One fish on a trained partitioned surrogate: SurrogateVecEnv with one environment.

    surrogate: a `Surrogate` or the path of one saved by `pdfs train surrogate`
    (`<run>/surrogate.pt`); task, obs_noise: TaskConfig, ObsNoiseConfig (defaults)."""

    def __init__(self, surrogate=None, task=None, obs_noise=None, seed: int = 0):
        from pdfs_train.config import TaskConfig
        from pdfs_train.envs.surrogate_env import SurrogateVecEnv
        from pdfs_train.surrogate.partitioned import Surrogate

        if surrogate is None:
            raise PdfsError(f"{SURROGATE_ID} needs a surrogate",
                            hint="gymnasium.make(..., surrogate='runs/<run>/surrogate.pt'), written by `pdfs train surrogate`")
        if isinstance(surrogate, (str, Path)):
            path = Path(surrogate)
            if not path.is_file():
                raise PdfsError(f"surrogate file {path} does not exist",
                                hint="pass the surrogate.pt that `pdfs train surrogate` wrote into its run folder")
            surrogate = Surrogate.load(path)
        self._attach(SurrogateVecEnv(surrogate, 1, task or TaskConfig(), obs_noise, seed=seed), seed)


def register() -> None:
    """Registers both ids with Gymnasium (again: no-op)."""
    if PLANT_ID not in gym.registry:
        gym.register(PLANT_ID, entry_point="pdfs_train.envs.single:FishPlantEnv")
    if SURROGATE_ID not in gym.registry:
        gym.register(SURROGATE_ID, entry_point="pdfs_train.envs.single:FishSurrogateEnv")
