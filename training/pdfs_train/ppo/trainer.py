"""PPO (CleanRL ppo_continuous_action.py structure) on a tensor vector environment.

A tensor vector environment has `num_envs`, `reset_tensor() -> obs (N, 12)`,
`step_tensor(a) -> (obs, reward, terminated, truncated, final_obs)` with same-step autoreset,
and `pop_episodes() -> list[dict]`; SurrogateVecEnv and PlantVecEnv are both.

`PPO` owns the agent, the observation normaliser (shared by every environment the agent
trains on) and one Adam; `run_phase(env, cfg, steps)` runs rollouts and updates with a phase's
hyperparameters (the two stages of Algorithm 2 call it with the surrogate and the CFD columns of
Table 3), each phase with its own Adam and reward scaler, as the paper's stages are separate
optimisation runs on one policy.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from pdfs_core.spec import obs_v1
from pdfs_train.config import PPOConfig
from pdfs_train.ppo.agent import Adam, Agent, clip_grad_norm_
from pdfs_train.ppo.ckernel import CKernelUnavailable, CStep
from pdfs_train.ppo.core import ObsNormalizer, RewardScaler, gae

_log = logging.getLogger(__name__)

KERNELS = ("c", "autograd")


def make_step(agent: Agent, opt: Adam, kernel: str):
    """(kernel name in use, CStep or None for autograd). `c` falls back to `autograd` with one
    logged warning where the C kernel cannot be built (no compiler, build error)."""
    if kernel == "c":
        try:
            return "c", CStep(agent, opt)
        except CKernelUnavailable as e:
            _log.warning("PPO: C update kernel unavailable (%s); using autograd (the same loss, gradient "
                         "and Adam to float rounding, several times slower; install a C compiler or set CC, "
                         "or set ppo.kernel = \"autograd\" to silence)", e)
            kernel = "autograd"
    if kernel == "autograd":
        return "autograd", None
    raise ValueError(f"unknown PPO kernel {kernel!r} (c or autograd)")


@dataclass
class PhaseLog:
    name: str
    env_steps: int = 0
    updates: int = 0
    seconds: float = 0.0
    rollout_seconds: float = 0.0
    update_seconds: float = 0.0
    curve: list[dict] = field(default_factory=list)
    """one entry per update: env_steps, seconds, mean return / e_pos / success of the episodes
    that ended in that rollout (null if none), approx_kl, clipfrac, losses"""

    def to_dict(self) -> dict:
        return {"name": self.name, "env_steps": self.env_steps, "updates": self.updates,
                "seconds": round(self.seconds, 3), "rollout_seconds": round(self.rollout_seconds, 3),
                "update_seconds": round(self.update_seconds, 3), "curve": self.curve}


class PhaseState:
    """Per-phase optimiser, reward scaler and the environment's current observation."""

    def __init__(self, ppo: "PPO", env, cfg: PPOConfig):
        self.env, self.cfg = env, cfg
        self.opt = Adam(ppo.agent.theta, cfg.lr, eps=1e-5)
        self.kernel, self.step = make_step(ppo.agent, self.opt, cfg.kernel)
        self.rs = RewardScaler(env.num_envs, cfg.gamma, cfg.clip_reward, cfg.norm_reward)
        raw = env.reset_tensor()
        ppo.obs_norm.update(raw)
        self.next_obs = ppo.obs_norm(raw)
        self.updates_done = 0


class PPO:
    def __init__(self, obs_dim: int, act_dim: int, cfg: PPOConfig, gen: torch.Generator):
        self.gen = gen
        self.agent = Agent(obs_dim, act_dim, init_log_std=cfg.init_log_std, gen=gen)
        self.obs_norm = ObsNormalizer(obs_dim, cfg.clip_obs, cfg.norm_obs)
        self.total_env_steps = 0

    def phase(self, env, cfg: PPOConfig) -> PhaseState:
        return PhaseState(self, env, cfg)

    @torch.no_grad()
    def rollout(self, st: PhaseState):
        env, cfg, ag = st.env, st.cfg, self.agent
        T, N = cfg.num_steps, env.num_envs
        obs = torch.empty(T, N, ag.obs_dim)
        acts = torch.empty(T, N, ag.act_dim)
        lps = torch.empty(T, N)
        vals = torch.empty(T, N)
        rews = torch.empty(T, N)
        ended = torch.empty(T, N, dtype=torch.bool)
        x = st.next_obs
        c_fwd = st.step.forward if st.kernel == "c" else None
        for t in range(T):
            a, lp, v = ag.sample(*c_fwd(x), self.gen) if c_fwd else ag.act(x, self.gen)
            obs[t], acts[t], lps[t], vals[t] = x, a, lp, v
            raw, r, term, trunc, final_raw = env.step_tensor(a)
            done = term | trunc
            self.obs_norm.update(raw)
            r = st.rs(r, done)
            if bool(trunc.any()):
                # time-limit truncation: bootstrap from the state the episode was cut at
                ti = trunc.nonzero(as_tuple=True)[0]
                r[ti] += cfg.gamma * ag.value(self.obs_norm(final_raw[ti]))
            rews[t], ended[t] = r, done
            x = self.obs_norm(raw)
        st.next_obs = x
        last_v = ag.value(x)
        adv, ret = gae(rews, vals, ended, last_v, cfg.gamma, cfg.gae_lambda)
        n = T * N
        self.total_env_steps += n
        return (obs.view(n, -1), acts.view(n, -1), lps.view(n), adv.view(n), ret.view(n), vals.view(n))

    def update(self, st: PhaseState, batch, lr: float) -> dict:
        cfg, ag = st.cfg, self.agent
        obs, acts, lps, adv, ret, vals = batch
        n = obs.shape[0]
        mb = cfg.minibatch_size
        k = n // mb
        st.opt.lr = lr
        stats = {}
        for epoch in range(cfg.update_epochs):
            perm = torch.randperm(n, generator=self.gen)[: k * mb]
            o, a, l, r, v = (t[perm].view(k, mb, *t.shape[1:]) for t in (obs, acts, lps, ret, vals))
            ad = adv[perm].view(k, mb)
            if cfg.norm_adv:
                ad = Agent.normalize_minibatch_adv(ad)
            if st.kernel == "c":
                on, an, ln, adn, rn, vn = (t.numpy() for t in (o, a, l, ad, r, v))
                st.step.epoch(on, an, ln, adn, rn, vn, cfg.clip_coef, cfg.ent_coef, cfg.vf_coef, cfg.clip_vloss,
                              cfg.max_grad_norm)
                # statistics of the last mini-batch after the epoch's updates (CleanRL logs these)
                pg, vl, ratio, logratio = (torch.as_tensor(z) for z in st.step.grad_stats(
                    on[-1], an[-1], ln[-1], adn[-1], rn[-1], vn[-1], cfg.clip_coef, cfg.ent_coef, cfg.vf_coef,
                    cfg.clip_vloss))
            else:
                for i in range(k):
                    ag.grad_autograd(o[i], a[i], l[i], ad[i], r[i], v[i], cfg.clip_coef, cfg.ent_coef, cfg.vf_coef,
                                     cfg.clip_vloss, False)
                    clip_grad_norm_(ag.grad, cfg.max_grad_norm)
                    st.opt.step(ag.grad)
                # statistics of the last mini-batch after the epoch's updates (CleanRL logs these)
                pg, vl, ratio, logratio = ag.grad_autograd(o[-1], a[-1], l[-1], ad[-1], r[-1], v[-1], cfg.clip_coef,
                                                           cfg.ent_coef, cfg.vf_coef, cfg.clip_vloss, False)
            approx_kl = float(((ratio - 1) - logratio).mean())
            stats = {"pg_loss": float(pg), "v_loss": float(vl), "approx_kl": approx_kl,
                     "clipfrac": float(((ratio - 1.0).abs() > cfg.clip_coef).float().mean()), "epochs": epoch + 1}
            if cfg.target_kl is not None and approx_kl > cfg.target_kl:
                break
        y, yp = ret.numpy(), vals.numpy()
        var_y = np.var(y)
        stats["explained_variance"] = float("nan") if var_y == 0 else float(1 - np.var(y - yp) / var_y)
        return stats

    def run_phase(self, st: PhaseState, steps: int, log: PhaseLog, callback=None, total_updates: int | None = None) -> PhaseLog:
        """Runs ceil(steps / batch) updates; lr decays linearly over `total_updates`
        (default: this call's updates) when cfg.anneal_lr."""
        cfg = st.cfg
        n_up = max(1, math.ceil(steps / cfg.batch_size)) if steps > 0 else 0
        total = total_updates or (st.updates_done + n_up)
        t_phase = time.perf_counter()
        for _ in range(n_up):
            frac = 1.0 - st.updates_done / total if cfg.anneal_lr else 1.0
            lr = cfg.lr * max(frac, 0.0)
            t0 = time.perf_counter()
            batch = self.rollout(st)
            t1 = time.perf_counter()
            stats = self.update(st, batch, lr)
            t2 = time.perf_counter()
            st.updates_done += 1
            log.updates += 1
            log.env_steps += cfg.batch_size
            log.rollout_seconds += t1 - t0
            log.update_seconds += t2 - t1
            eps = st.env.pop_episodes()
            entry = {"env_steps": log.env_steps, "seconds": round(log.rollout_seconds + log.update_seconds, 3),
                     "episodes": len(eps), "lr": lr, "std": float(self.agent.p["log_std"].exp().mean())}
            entry.update(episode_summary(eps))
            entry.update({k: (round(v, 6) if isinstance(v, float) else v) for k, v in stats.items()})
            log.curve.append(entry)
            if callback is not None:
                callback(entry)
        log.seconds += time.perf_counter() - t_phase
        return log

    # ---- checkpoint content ------------------------------------------------------------
    def checkpoint_dict(self, config: dict, seed: int, stage: str, git_rev: str) -> dict:
        return {
            "format": "pdfs-ckpt-1",
            "config": config,
            "spec_id": obs_v1.SPEC_ID,
            "actor": self.agent.actor_module().state_dict(),
            "log_std": self.agent.p["log_std"].detach().clone(),
            "critic": self.agent.critic_module().state_dict(),
            "obs_rms": {"mean": self.obs_norm.rms.mean.copy(), "var": self.obs_norm.rms.var.copy(),
                        "count": float(self.obs_norm.rms.count)},
            "seed": int(seed),
            "stage": stage,
            "git_rev": git_rev,
        }

    def load_checkpoint_dict(self, ck: dict) -> None:
        self.agent.load_modules(ck["actor"], ck["critic"], ck["log_std"])
        rms = ck["obs_rms"]
        self.obs_norm.rms.mean = np.asarray(rms["mean"], np.float64).copy()
        self.obs_norm.rms.var = np.asarray(rms["var"], np.float64).copy()
        self.obs_norm.rms.count = float(rms["count"])
        self.obs_norm._refresh()


def episode_summary(eps: list[dict]) -> dict:
    if not eps:
        return {"ep_return": None, "ep_e_pos": None, "ep_success": None}
    return {"ep_return": float(np.mean([e["return"] for e in eps])),
            "ep_e_pos": float(np.mean([e["e_pos"] for e in eps])),
            "ep_success": float(np.mean([e["success"] for e in eps]))}
