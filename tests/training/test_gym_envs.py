"""The plant and the surrogate as registered Gymnasium environments: `gymnasium.make` finds
them after `import pdfs_train.envs`, they pass Gymnasium's own `check_env`, and a step is one
fish of the vector environment the PPO loop uses."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pdfs_train.envs  # noqa: F401 (registers the ids)
from pdfs_core.errors import PdfsError
from pdfs_train.config import TaskConfig
from pdfs_train.envs.plant_env import PlantVecEnv
from pdfs_train.envs.single import PLANT_ID, SURROGATE_ID, FishPlantEnv, FishSurrogateEnv
from pdfs_train.envs.surrogate_env import SurrogateVecEnv

# obs_v1's raw features are unbounded by design (the policy clips after normalising)
UNBOUNDED_OBS = pytest.mark.filterwarnings("ignore:.*A Box observation space (minimum|maximum) value is")


def test_both_ids_are_registered():
    assert {PLANT_ID, SURROGATE_ID} <= set(gymnasium.registry)
    assert PLANT_ID == "pdfs/FishPlant-v0" and SURROGATE_ID == "pdfs/FishSurrogate-v0"


@UNBOUNDED_OBS
def test_plant_env_passes_check_env():
    env = gymnasium.make(PLANT_ID)
    assert isinstance(env.unwrapped, FishPlantEnv)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (12,) and obs.dtype == np.float32 and obs in env.observation_space
    env.close()


@UNBOUNDED_OBS
def test_surrogate_env_passes_check_env(random_surrogate):
    env = gymnasium.make(SURROGATE_ID, surrogate=random_surrogate)
    assert isinstance(env.unwrapped, FishSurrogateEnv)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_surrogate_env_loads_a_saved_surrogate(random_surrogate, tmp_path):
    path = tmp_path / "surrogate.pt"
    random_surrogate.save(path)
    env = gymnasium.make(SURROGATE_ID, surrogate=str(path))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (12,)
    with pytest.raises(PdfsError, match="needs a surrogate"):
        gymnasium.make(SURROGATE_ID)
    with pytest.raises(PdfsError, match="does not exist"):
        gymnasium.make(SURROGATE_ID, surrogate=str(tmp_path / "missing.pt"))


def test_a_step_is_one_fish_of_the_vector_env(random_surrogate):
    a = np.array([0.3, -0.2, 0.1], np.float32)
    for single, vec in ((FishPlantEnv(seed=5), PlantVecEnv(1, TaskConfig(), seed=5)),
                        (FishSurrogateEnv(random_surrogate, seed=5), SurrogateVecEnv(random_surrogate, 1, TaskConfig(), seed=5))):
        o1, _ = single.reset(seed=7)
        v1, _ = vec.reset(seed=7)
        assert np.array_equal(o1, v1[0])
        o2, r, term, trunc, _ = single.step(a)
        w2, wr, wterm, wtrunc, info = vec.step(a[None])
        assert np.array_equal(o2, info["final_obs"][0]) and r == float(wr[0])
        assert (term, trunc) == (bool(wterm[0]), bool(wtrunc[0]))


def test_an_episode_ends_with_its_last_observation(random_surrogate):
    env = FishSurrogateEnv(random_surrogate, task=TaskConfig(), seed=1)
    env.reset(seed=1)
    for _ in range(TaskConfig().max_cycles + 1):
        obs, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        if term or trunc:
            break
    assert term or trunc
    assert "episode" in info and info["episode"]["length"] >= 1
    if term:
        assert obs[5] == 0.0   # t_left: the horizon is reached in the last observation
