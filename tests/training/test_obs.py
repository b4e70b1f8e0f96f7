"""obs_v1 features against hand computations (contracts.md 5)."""

import math

import numpy as np
import torch

from pdfs_train.envs import obs as O
from pdfs_train.envs.surrogate_env import SurrogateVecEnv
from pdfs_train.config import TaskConfig


def test_target_and_velocity_by_hand():
    # fish at (1, 2) heading +90 deg; target at (1, 4): 2 m ahead, 0 lateral
    f, l = O.target_body(np.array([1.0]), np.array([4.0]), np.array([1.0]), np.array([2.0]), np.array([math.pi / 2]))
    assert np.allclose([f[0], l[0]], [2.0, 0.0])
    # target at (0, 2): 1 m to the left
    f, l = O.target_body(np.array([0.0]), np.array([2.0]), np.array([1.0]), np.array([2.0]), np.array([math.pi / 2]))
    assert np.allclose([f[0], l[0]], [0.0, 1.0])
    # moved from (0,0) to (0.1, 0) in 0.5 s with heading 0 -> u = 0.2, v = 0; heading +90 -> u = 0, v = -0.2
    u, v = O.fix_velocity(np.array([0.1, 0.1]), np.array([0.0, 0.0]), np.array([0.0, math.pi / 2]),
                          np.array([0.0, 0.0]), np.array([0.0, 0.0]), np.array([1.5, 1.5]), np.array([1.0, 1.0]),
                          np.array([True, True]))
    assert np.allclose(u, [0.2, 0.0]) and np.allclose(v, [0.0, -0.2])
    u, v = O.fix_velocity(np.array([0.1]), np.array([0.0]), np.array([0.0]), np.array([0.0]), np.array([0.0]),
                          np.array([1.5]), np.array([1.5]), np.array([True]))
    assert u[0] == 0.0 and v[0] == 0.0                      # no new fix
    assert O.fix_age(np.array([5.0, 5.0, 5.0]), np.array([4.9, 1.0, 0.0]), np.array([True, True, False])).tolist() == \
        [O.fix_age(np.array([5.0]), np.array([4.9]), np.array([True]))[0], 2.0, 2.0]
    assert O.time_left(np.array([10.0, 10.0]), np.array([3.0, 12.0])).tolist() == [7.0, 0.0]


def test_board_bookkeeping_by_hand():
    b = O.ObsV1Board(1)
    b.reset([0], np.array([[2.0, 0.5]]), np.array([10.0]), np.array([100.0]))
    b.on_fix(0, 99.99, 0.0, 0.0, 0.0)
    o = b.decide(np.array([100.0]))
    assert o.dtype == np.float32 and o.shape == (1, 12)
    assert np.allclose(o[0], [2.0, 0.5, 0, 0, 0, 10.0, 0, 0, 0, 0, 0, 0.01], atol=1e-6)
    b.set_action(np.array([[0.5, -0.25, 2.0]]))               # clipped to [-1, 1]
    for k in range(50):                                       # half a second of 100 Hz samples
        b.on_sample(np.array([0.2]), np.array([4.0]))
    b.on_fix(0, 100.48, 0.1, 0.0, 0.0)
    o = b.decide(np.array([100.5]))
    # u = 0.1 m / (100.48 - 99.99) s; target (2, .5) from (0.1, 0): fwd 1.9, lat 0.5
    assert np.allclose(o[0], [1.9, 0.5, 0.1 / 0.49, 0.0, 0.2, 9.5, 4.0, 0.5, -0.25, 1.0, 0.5, 0.02], atol=1e-5)


def test_surrogate_env_first_obs_and_step_shapes(random_surrogate):
    env = SurrogateVecEnv(random_surrogate, 8, TaskConfig(), seed=1)
    o = env.reset_tensor()
    # at trial start: cycle features 0, t_left = horizon, target from the noisy fix near the origin
    assert torch.allclose(o[:, 2:5], torch.zeros(8, 3)) and torch.allclose(o[:, 6:11], torch.zeros(8, 5))
    assert torch.allclose(o[:, 5], env.horizon)
    assert torch.allclose(o[:, 0], env.target[:, 0], atol=0.02) and torch.allclose(o[:, 1], env.target[:, 1], atol=0.07)
    assert ((o[:, 11] >= 0) & (o[:, 11] < 0.02)).all()
    a = torch.full((8, 3), 0.3)
    o2, r, term, trunc, fin = env.step_tensor(a)
    assert o2.shape == (8, 12) and r.shape == (8,) and term.dtype == torch.bool
    assert torch.allclose(o2[:, 7:10], torch.full((8, 3), 0.3))            # a_prev
    assert torch.allclose(o2[:, 10], env.s[:, env.i_t])                   # t_cyc is the predicted duration
    assert torch.allclose(o2[:, 5], (env.horizon - env.t).clamp(min=0))
    # gymnasium API
    obs, info = env.reset(seed=3)
    obs, rew, te, tr, infos = env.step(np.zeros((8, 3), np.float32))
    assert obs.shape == (8, 12) and "final_obs" in infos and infos["_final_obs"].shape == (8,)
