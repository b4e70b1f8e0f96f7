"""PPO pieces with known answers: running statistics, reward scaling, GAE.

Semantics follow CleanRL ppo_continuous_action.py with gymnasium's NormalizeObservation /
NormalizeReward wrappers (clip 10), and its GAE recursion, with one addition that CleanRL
lacks (CleanRL issues 198, 457): when an episode is *truncated* (time limit, not a terminal
state), the reward of that step gets + gamma * V(final_obs), the value of the state the
episode was cut at, and the episode then counts as ended for the recursion.
"""

from __future__ import annotations

import numpy as np
import torch


class RunningMeanStd:
    """Parallel (Chan et al.) running mean/variance in float64, as gymnasium's."""

    def __init__(self, shape=(), epsilon: float = 1e-4):
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = float(epsilon)

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64)
        bm, bv, bc = x.mean(0), x.var(0), x.shape[0]
        delta = bm - self.mean
        tot = self.count + bc
        self.mean = self.mean + delta * bc / tot
        m2 = self.var * self.count + bv * bc + delta ** 2 * self.count * bc / tot
        self.var = m2 / tot
        self.count = tot

    def state(self) -> dict:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": self.count}

    @classmethod
    def from_state(cls, d: dict) -> "RunningMeanStd":
        r = cls(np.asarray(d["mean"]).shape)
        r.mean = np.asarray(d["mean"], np.float64).copy()
        r.var = np.asarray(d["var"], np.float64).copy()
        r.count = float(d["count"])
        return r


class ObsNormalizer:
    """z = clip((x - mean) / sqrt(var + 1e-8), -clip, clip); the statistics travel in the
    checkpoint (`obs_rms`) and the export computes inv_std = 1 / sqrt(var + 1e-8)."""

    EPS = 1e-8

    def __init__(self, dim: int, clip: float = 10.0, enabled: bool = True):
        self.rms = RunningMeanStd((dim,))
        self.clip = clip
        self.enabled = enabled
        self._refresh()

    def _refresh(self) -> None:
        self._mean = torch.as_tensor(self.rms.mean, dtype=torch.float32)
        self._inv = torch.as_tensor(1.0 / np.sqrt(self.rms.var + self.EPS), dtype=torch.float32)

    def update(self, x: torch.Tensor) -> None:
        if self.enabled:
            self.rms.update(x.double().numpy())
            self._refresh()

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        return ((x - self._mean) * self._inv).clamp_(-self.clip, self.clip)


class RewardScaler:
    """gymnasium NormalizeReward: r / sqrt(var(discounted return) + 1e-8), clipped; the
    discounted return restarts after every episode end."""

    def __init__(self, num_envs: int, gamma: float, clip: float = 10.0, enabled: bool = True):
        self.rms = RunningMeanStd(())
        self.ret = np.zeros(num_envs, np.float64)
        self.gamma, self.clip, self.enabled = gamma, clip, enabled

    def __call__(self, r: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return r
        rn = r.double().numpy()
        self.ret = self.ret * self.gamma + rn
        self.rms.update(self.ret)
        self.ret[done.numpy()] = 0.0
        return torch.as_tensor(np.clip(rn / np.sqrt(self.rms.var + 1e-8), -self.clip, self.clip), dtype=torch.float32)

    @property
    def scale(self) -> float:
        return float(np.sqrt(self.rms.var + 1e-8)) if self.enabled else 1.0


def gae(rewards: torch.Tensor, values: torch.Tensor, ended: torch.Tensor, last_value: torch.Tensor,
        gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a rollout shaped (T, N).

    rewards[t]: reward of step t (truncation bootstraps already added); values[t] = V(obs[t]);
    ended[t]: the episode ended at step t (terminated or truncated), so obs[t+1] is a fresh
    start; last_value = V(obs[T]). Returns (advantages, returns = advantages + values)."""
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(last_value)
    notdone = 1.0 - ended.to(rewards.dtype)
    for t in reversed(range(T)):
        nv = last_value if t == T - 1 else values[t + 1]
        delta = rewards[t] + gamma * nv * notdone[t] - values[t]
        last = delta + gamma * lam * notdone[t] * last
        adv[t] = last
    return adv, adv + values
