"""Flows on the surrogate (config `surrogate_flow`, envs/surrogate_env.py): still water is the
environment without flows step for step; a current carries the fish by the lag's exact
solution, fish by fish as dealt out; the realisation follows the one seeding path; the config
names a bad spec."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from pdfs_train.config import ConfigError, SurrogateFlowConfig, TaskConfig, load_config
from pdfs_train.envs.surrogate_env import SurrogateVecEnv

# one long episode per fish: every horizon 20 s, far beyond the cycles stepped here
LONG = dataclasses.replace(TaskConfig(), dist_min=1.0, dist_max=1.5, horizon_min=20.0, horizon_max=20.0)


def run(sur, flows=None, n=4, steps=12, seed=7, lag=1.5, task=LONG):
    flow = None if flows is None else SurrogateFlowConfig(flows=tuple(flows), lag_s=lag)
    env = SurrogateVecEnv(sur, n, task, seed=seed, flow=flow)
    env.reset_tensor()
    g = torch.Generator().manual_seed(11)
    out = []
    for _ in range(steps):
        a = torch.rand(n, 3, generator=g) * 2 - 1
        obs, rew, term, trunc, _ = env.step_tensor(a)
        assert not bool((term | trunc).any())
        out.append((obs.clone(), rew.clone(), env.pose.clone(), env.t.clone()))
    return out


def test_still_water_is_the_environment_without_flows(random_surrogate):
    for (o1, r1, p1, _), (o2, r2, p2, _) in zip(run(random_surrogate), run(random_surrogate, [""])):
        assert torch.equal(o1, o2) and torch.equal(r1, r2) and torch.equal(p1, p2)


def test_a_current_carries_each_fish_it_is_dealt_by_the_lag(random_surrogate):
    U, tau = 0.05, 1.5
    still = run(random_surrogate)
    flow = run(random_surrogate, ["", f"inflow={U}"], lag=tau)
    for (_, _, p0, t), (_, _, p1, _) in zip(still, flow):
        t = t.double().numpy()
        d = (p1 - p0).double().numpy()
        # fish 0 and 2 in still water, 1 and 3 in the current (round-robin)
        np.testing.assert_array_equal(d[[0, 2]], 0.0)
        expect = -U * (t - tau * (1 - np.exp(-t / tau)))          # at rest over ground at t = 0
        np.testing.assert_allclose(d[[1, 3], 0], expect[[1, 3]], atol=2e-5)
        np.testing.assert_allclose(d[[1, 3], 1:], 0.0, atol=1e-6)  # no sideways carry, no turn
    # the fish sees it: its observations differ from still water's once it has drifted
    assert not torch.equal(still[-1][0][1], flow[-1][0][1]) and torch.equal(still[-1][0][0], flow[-1][0][0])


def test_a_shorter_lag_carries_the_fish_sooner(random_surrogate):
    still = run(random_surrogate)[-1][2]
    slow = run(random_surrogate, ["inflow=0.05"], lag=3.0)[-1][2]
    fast = run(random_surrogate, ["inflow=0.05"], lag=0.3)[-1][2]
    assert ((fast - still)[:, 0] < (slow - still)[:, 0]).all()


def test_gusts_and_waves_follow_the_seed(random_surrogate):
    flows = ["inflow=0.05,gust=0.2", "lateral=0.2"]
    a, b = run(random_surrogate, flows, seed=3), run(random_surrogate, flows, seed=3)
    c = run(random_surrogate, flows, seed=4)
    assert all(torch.equal(x[2], y[2]) for x, y in zip(a, b))
    still = run(random_surrogate, seed=3)
    assert not torch.equal(a[-1][2], still[-1][2])
    # another seed: another wave-maker phase and gust sequence (and other tasks, so compare drifts)
    da = (a[-1][2] - still[-1][2])[:, :2]
    dc = (c[-1][2] - run(random_surrogate, seed=4)[-1][2])[:, :2]
    assert not torch.allclose(da, dc)


def test_config_names_a_bad_flow_or_lag(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('base = "quick"\n[surrogate_flow]\nflows = ["inflow=fast"]\n')
    with pytest.raises(ConfigError, match="surrogate_flow.flows"):
        load_config(f)
    f.write_text('base = "quick"\n[surrogate_flow]\nflows = ["inflow=0.05"]\nlag_s = 0\n')
    with pytest.raises(ConfigError, match="surrogate_flow.lag_s"):
        load_config(f)
    f.write_text('base = "quick"\n[surrogate_flow]\nflows = ["", "inflow=0.05,gust=0.2"]\n')
    assert load_config(f).surrogate_flow.flows == ("", "inflow=0.05,gust=0.2")
    assert math.isclose(load_config(f).surrogate_flow.lag_s, 1.5)
