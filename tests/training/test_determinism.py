"""The same seed gives identical results: seeding, the gait schedules and dataset
recording on the plant, the surrogate env, and a short PPO run."""

import dataclasses

import numpy as np
import torch

from pdfs_train.config import PPOConfig, TaskConfig, quick_config
from pdfs_train.dataset import gait_schedule, record
from pdfs_train.envs.surrogate_env import SurrogateVecEnv
from pdfs_train.ppo.trainer import PPO, PhaseLog
from pdfs_train.seeding import derive_seed, np_rng, torch_gen


def test_derived_streams_are_stable_and_distinct():
    assert derive_seed(0, "a") == derive_seed(0, "a") != derive_seed(0, "b") != derive_seed(1, "a")
    assert np_rng(3, "x").uniform() == np_rng(3, "x").uniform()
    assert torch.equal(torch.rand(4, generator=torch_gen(3, "x")), torch.rand(4, generator=torch_gen(3, "x")))


def test_schedule_has_switches_of_both_signs_and_sizes():
    cfg = quick_config().dataset
    a = gait_schedule(200, 30, cfg, 0.05, np_rng(0, "t"))
    d = np.diff(a[:, :, 0], axis=1).ravel()
    assert (np.abs(d) <= 0.05).mean() > 0.3                    # const
    assert (d > 0.05).mean() > 0.2 and (d < -0.05).mean() > 0.2
    assert (np.abs(d) > 0.8).mean() > 0.05                     # large jumps
    assert ((np.abs(d) > 0.05) & (np.abs(d) <= 0.3)).mean() > 0.15
    assert np.array_equal(a, gait_schedule(200, 30, cfg, 0.05, np_rng(0, "t")))


def test_dataset_recording_is_deterministic():
    cfg = quick_config()
    cfg.dataset = dataclasses.replace(cfg.dataset, n_episodes=8, cycles_per_episode=3, n_fish=4)
    d1, d2 = record(cfg, log=lambda s: None), record(cfg, log=lambda s: None)
    for k in ("state", "action", "pose", "time", "energy", "split"):
        assert np.array_equal(getattr(d1, k), getattr(d2, k)), k
    assert (d1.state[:, 1:, 4] > 0.1).all()                    # cycles took time
    assert set(d1.split.tolist()) == {0, 1, 2}


def _short_ppo(sur, seed):
    cfg = PPOConfig(num_envs=16, num_steps=16, minibatch_size=64, update_epochs=2)
    env = SurrogateVecEnv(sur, cfg.num_envs, TaskConfig(), seed=seed)
    ppo = PPO(12, 3, cfg, torch_gen(seed, "ppo"))
    log = ppo.run_phase(ppo.phase(env, cfg), 3 * cfg.batch_size, PhaseLog("t"))
    return ppo.agent.theta.clone(), ppo.obs_norm.rms.mean.copy(), [c["pg_loss"] for c in log.curve]


def test_short_ppo_run_repeats_exactly(random_surrogate):
    a = _short_ppo(random_surrogate, 5)
    b = _short_ppo(random_surrogate, 5)
    c = _short_ppo(random_surrogate, 6)
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert not torch.equal(a[0], c[0])
