"""PlantVecEnv on the MuJoCo plant: horizon termination, same-step autoreset, e_pos at T,
returns = summed rewards, and obs_v1 from the board's bookkeeping."""

import numpy as np

from pdfs_train.config import TaskConfig
from pdfs_train.envs.plant_env import PlantVecEnv


def test_episodes_end_at_the_horizon_and_restart():
    task = TaskConfig(dist_min=0.15, dist_max=0.2, lateral_max=0.05, horizon_min=1.0, horizon_max=1.0)
    env = PlantVecEnv(2, task, seed=0)
    obs, _ = env.reset()
    assert np.allclose(obs[:, 5], 1.0) and (obs[:, 0] > 0.1).all()          # t_left = T, target ahead
    assert np.allclose(obs[:, 2:5], 0) and np.allclose(obs[:, 7:11], 0)      # trial start
    total = np.zeros(2)
    ended = np.zeros(2, bool)
    for _ in range(20):
        obs, r, term, trunc, info = env.step(np.tile([1.0, 0.0, 0.0], (2, 1)))
        total += np.where(ended, 0.0, r)
        assert not trunc.any()
        for i in np.nonzero(term & ~ended)[0]:
            assert np.isclose(obs[i, 5], env.horizon[i]) and np.allclose(obs[i, 7:11], 0)   # fresh trial obs
            assert info["_final_obs"][i] and info["final_obs"][i, 5] == 0.0                 # last obs: t_left 0
        ended |= term
        if ended.all():
            break
    assert ended.all()
    eps = env.pop_episodes()
    assert len(eps) >= 2
    for e in eps:
        assert e["terminated"] and e["length"] >= 3 and 0 <= e["e_pos"] < 1.0
        assert e["energy_j"] > 0 and (e["cot"] is None or e["cot"] > 0)
    assert np.allclose(sorted(total), sorted(e["return"] for e in eps[:2]), atol=1e-4)


def test_observation_is_the_board_computation():
    env = PlantVecEnv(1, TaskConfig(), seed=1)
    env.reset()
    obs, *_ = env.step(np.array([[0.0, 0.5, 0.0]]))
    o = obs[0]
    # a_prev is the action; t_cyc the cycle just run (first cycle from rest: nu converges from 0)
    assert np.allclose(o[7:10], [0.0, 0.5, 0.0]) and 0.3 < o[10] < 1.5
    assert 0.0 <= o[11] <= 0.1                                  # a fix within the last tracker periods
    assert o[6] > 0.5                                            # electrical power while swimming, W
    assert np.isclose(o[5], env.horizon[0] - o[10], atol=2e-3)  # t_left
    pose = env.sim.pose()[0]
    dx, dy = env.target[0] - pose[:2]
    fwd = dx * np.cos(pose[2]) + dy * np.sin(pose[2])
    assert abs(o[0] - fwd) < 0.03                                # from the (noisy, latent) fix


def test_rollout_observations_for_the_exporter():
    from pdfs_train.envs import rollout_observations

    obs = rollout_observations(lambda o: np.zeros((len(o), 3)), 20, seed=0, num_envs=4)
    assert obs.shape == (20, 12) and obs.dtype == np.float32
    assert np.isfinite(obs).all() and (obs[4:, 10] > 0).all()          # after the first decisions: cycles ran


def test_a_list_of_flows_gives_each_fish_its_own():
    """refine.flows: the specs are dealt out to the fish round-robin; fish 0 and 2 swim in
    still water exactly as in an all-still env, fish 1 and 3 feel the head-on current."""
    task = TaskConfig(dist_min=1.0, dist_max=1.0, lateral_max=0.0, horizon_min=8.0, horizon_max=8.0)
    mixed = PlantVecEnv(4, task, seed=3, flow=["", "inflow=0.1"])
    still = PlantVecEnv(4, task, seed=3)
    assert [s.inflow for s in mixed.sim.batch.flows] == [0.0, 0.1, 0.0, 0.1]
    mixed.reset(); still.reset()
    a = np.tile([0.5, 0.5, 0.0], (4, 1))
    for _ in range(8):
        om, *_ = mixed.step(a)
        os_, *_ = still.step(a)
    assert np.array_equal(om[[0, 2]], os_[[0, 2]])
    dx = mixed.sim.pose()[:, 0] - still.sim.pose()[:, 0]
    assert (dx[[1, 3]] < -0.1).all(), dx
