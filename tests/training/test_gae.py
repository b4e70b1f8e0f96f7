"""Known answers for GAE and the truncation bootstrap."""

import numpy as np
import torch

from pdfs_train.ppo.core import RewardScaler, RunningMeanStd, gae


def _gae_reference(r, v, ended, last_v, gamma, lam):
    """Straight from the definition: A_t = sum_l (gamma lam)^l delta_t+l within the episode."""
    T = len(r)
    nxt = list(v[1:]) + [last_v]
    delta = [r[t] + gamma * nxt[t] * (0.0 if ended[t] else 1.0) - v[t] for t in range(T)]
    adv = []
    for t in range(T):
        a, w = 0.0, 1.0
        for k in range(t, T):
            a += w * delta[k]
            if ended[k]:
                break
            w *= gamma * lam
        adv.append(a)
    return np.array(adv)


def test_gae_known_answer_by_hand():
    # 3 steps, one env, no episode end: gamma=0.5, lam=0.5
    r = torch.tensor([[1.0], [0.0], [2.0]])
    v = torch.tensor([[0.5], [1.0], [0.0]])
    ended = torch.zeros(3, 1, dtype=torch.bool)
    adv, ret = gae(r, v, ended, torch.tensor([4.0]), 0.5, 0.5)
    # delta = [1 + .5*1 - .5, 0 + .5*0 - 1, 2 + .5*4 - 0] = [1, -1, 4]
    # A2 = 4; A1 = -1 + .25*4 = 0; A0 = 1 + .25*0 = 1
    assert torch.allclose(adv[:, 0], torch.tensor([1.0, 0.0, 4.0]))
    assert torch.allclose(ret[:, 0], torch.tensor([1.5, 1.0, 4.0]))


def test_gae_episode_end_cuts_the_sum():
    r = torch.tensor([[1.0], [1.0], [1.0]])
    v = torch.tensor([[0.0], [10.0], [0.0]])
    ended = torch.tensor([[False], [True], [False]])
    adv, _ = gae(r, v, ended, torch.tensor([100.0]), 1.0, 1.0)
    # step 1 ends: delta1 = 1 - 10 = -9 (no bootstrap); delta0 = 1 + 10 - 0 = 11; A0 = 11 - 9 = 2
    # step 2: delta2 = 1 + 100 - 0 = 101
    assert torch.allclose(adv[:, 0], torch.tensor([2.0, -9.0, 101.0]))


def test_gae_matches_definition_on_random_rollouts():
    g = torch.Generator().manual_seed(3)
    T, N, gamma, lam = 17, 5, 0.97, 0.9
    r = torch.randn(T, N, generator=g, dtype=torch.float64)
    v = torch.randn(T, N, generator=g, dtype=torch.float64)
    ended = torch.rand(T, N, generator=g) < 0.2
    last = torch.randn(N, generator=g, dtype=torch.float64)
    adv, _ = gae(r, v, ended, last, gamma, lam)
    for n in range(N):
        ref = _gae_reference(r[:, n].tolist(), v[:, n].tolist(), ended[:, n].tolist(), float(last[n]), gamma, lam)
        np.testing.assert_allclose(adv[:, n].numpy(), ref, rtol=1e-10, atol=1e-10)


class _TruncEnv:
    """One env, constant reward 1, every episode truncated after 2 steps (never terminal)."""

    num_envs = 1

    def __init__(self):
        self.k = 0

    def reset_tensor(self):
        self.k = 0
        return torch.zeros(1, 12)

    def step_tensor(self, a):
        self.k += 1
        trunc = torch.tensor([self.k % 2 == 0])
        final = torch.full((1, 12), float(self.k))
        obs = torch.zeros(1, 12) if bool(trunc) else final
        return obs, torch.ones(1), torch.zeros(1, dtype=torch.bool), trunc, final

    def pop_episodes(self):
        return []


def test_truncation_bootstraps_value_of_final_obs():
    from pdfs_train.config import PPOConfig
    from pdfs_train.ppo.trainer import PPO

    cfg = PPOConfig(num_envs=1, num_steps=4, norm_obs=False, norm_reward=False, gamma=0.9, gae_lambda=1.0)
    ppo = PPO(12, 3, cfg, torch.Generator().manual_seed(0))
    # a critic with a known value: V(x) = x[0] * 2 + 3 (set the last layer to read a linear feature)
    with torch.no_grad():
        ppo.agent.theta.zero_()
        H = ppo.agent.hidden
        ppo.agent.p["W1"][H, 0] = 1e-3          # critic hidden unit 0 ~ 1e-3 x0 (tanh linear)
        ppo.agent.p["cW2"][0, 0] = 1.0
        ppo.agent.p["cW3"][0, 0] = 2.0 / 1e-3
        ppo.agent.p["cb3"][0] = 3.0
    st = ppo.phase(_TruncEnv(), cfg)
    obs, acts, lps, adv, ret, vals = ppo.rollout(st)
    v_final = float(ppo.agent.value(torch.full((1, 12), 2.0)))   # value of the state cut at step 2
    assert abs(v_final - 7.0) < 1e-2
    # steps 0,1 form episode 1 (truncated at step 1), steps 2,3 episode 2 (truncated at 3)
    # return of step 1 = 1 + 0.9 V(final_obs=2); step 0 = 1 + 0.9 * R1
    r1 = 1 + 0.9 * v_final
    assert abs(float(ret[1]) - r1) < 1e-4
    assert abs(float(ret[0]) - (1 + 0.9 * r1)) < 1e-4
    v_final4 = float(ppo.agent.value(torch.full((1, 12), 4.0)))
    assert abs(float(ret[3]) - (1 + 0.9 * v_final4)) < 1e-4


def test_running_mean_std_matches_numpy():
    rng = np.random.default_rng(0)
    rms = RunningMeanStd((3,), epsilon=0.0)
    chunks = [rng.normal(2.0, 3.0, (n, 3)) for n in (5, 1, 17, 8)]
    rms.update(chunks[0])
    for c in chunks[1:]:
        rms.update(c)
    allx = np.concatenate(chunks)
    np.testing.assert_allclose(rms.mean, allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose(rms.var, allx.var(0), rtol=1e-12)


def test_reward_scaler_restarts_return_after_episode_end():
    rs = RewardScaler(2, gamma=0.5, clip=10.0)
    rs(torch.tensor([1.0, 1.0]), torch.tensor([True, False]))
    assert rs.ret.tolist() == [0.0, 1.0]
    rs(torch.tensor([1.0, 1.0]), torch.tensor([False, False]))
    assert rs.ret.tolist() == [1.0, 1.5]
