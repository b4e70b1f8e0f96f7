"""task.gait_change_penalty: the reward of every decision but an episode's first loses
penalty * ((a0_t - a0_t-1)^2 + (a1_t - a1_t-1)^2), in the surrogate and the plant environment
alike; 0 (the default) changes nothing."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from pdfs_train.config import ObsNoiseConfig, TaskConfig
from pdfs_train.envs.plant_env import PlantVecEnv
from pdfs_train.envs.surrogate_env import SurrogateVecEnv

PENALTY = 0.25
ACTIONS = np.array([[[0.2, -0.5, 0.1], [-0.4, 0.3, 0.0]],
                    [[0.9, 0.5, -0.3], [-0.4, 0.3, 0.8]],      # fish 1: only steering moves
                    [[-0.9, -0.5, 0.0], [0.6, -1.0, 0.0]]], np.float32)


def _want(a_seq):
    out = [np.zeros(a_seq.shape[1])]
    for k in range(1, len(a_seq)):
        d = a_seq[k, :, :2] - a_seq[k - 1, :, :2]
        out.append(PENALTY * (d * d).sum(1))
    return np.array(out)


def _rewards(make, penalty):
    env = make(dataclasses.replace(TaskConfig(max_cycles=200), gait_change_penalty=penalty))
    env.reset(seed=3)
    return np.array([np.asarray(env.step(a)[1], np.float64) for a in ACTIONS])


def test_surrogate_env(random_surrogate):
    make = lambda task: SurrogateVecEnv(random_surrogate, 2, task, ObsNoiseConfig(), seed=5)  # noqa: E731
    base, pen = _rewards(make, 0.0), _rewards(make, PENALTY)
    np.testing.assert_allclose(base - pen, _want(ACTIONS), rtol=0, atol=1e-6)
    assert (base - pen)[1, 1] == 0.0                    # steering is free


def test_plant_env():
    make = lambda task: PlantVecEnv(2, task, seed=5)     # noqa: E731
    base, pen = _rewards(make, 0.0), _rewards(make, PENALTY)
    np.testing.assert_allclose(base - pen, _want(ACTIONS), rtol=0, atol=1e-6)


def test_an_episodes_first_decision_is_not_penalised(random_surrogate):
    task = dataclasses.replace(TaskConfig(max_cycles=200), gait_change_penalty=PENALTY)
    env = SurrogateVecEnv(random_surrogate, 2, task, ObsNoiseConfig(), seed=5)
    env.reset(seed=3)
    env.step(ACTIONS[0])
    env.ep_len[0] = 0                                     # fish 0 just started a new episode
    base = SurrogateVecEnv(random_surrogate, 2, dataclasses.replace(task, gait_change_penalty=0.0), ObsNoiseConfig(), seed=5)
    base.reset(seed=3)
    base.step(ACTIONS[0])
    base.ep_len[0] = 0
    d = np.asarray(base.step(ACTIONS[2])[1]) - np.asarray(env.step(ACTIONS[2])[1])
    assert d[0] == 0.0 and d[1] > 0
    assert torch.is_tensor(env.a_prev)
