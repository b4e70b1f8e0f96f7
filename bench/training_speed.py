"""Training throughput, one run, ratios against baselines measured in the same process.

    .venv/bin/python bench/training_speed.py [--json] [--quick] [--surrogate runs/X/surrogate.pt]

Measures (medians over repeats):
- surrogate_cycle_steps_per_s: SurrogateVecEnv.step_tensor with `--envs` environments in one
  tensor (Table 1 experts routed by mode; random actions, so all three modes occur), 2 threads;
- plant_cycle_steps_per_s: PlantVecEnv (the MuJoCo reference plant, 16 fish, sensors and
  tracker) cycle-steps per second; surrogate_vs_plant = the ratio (target >= 1000);
- ppo_env_steps_per_s: this project's PPO on the surrogate env with the Table 3 surrogate
  column (64 envs x 32 steps = 2048 per update, mini-batch 64, 10 epochs), updates included
  (target >= 20,000), with the default update kernel (`ppo_kernel`: the one actually used,
  `c` unless it fell back), the rollout / update seconds per update, and the same with the
  autograd path (`ppo_autograd_kernel_*`: the oracle, and the fallback without a C compiler)
  as the in-run baseline of the kernel, with `ppo_c_vs_autograd` the ratio;
- sb3_ppo_env_steps_per_s: Stable-Baselines3 PPO on the same environment with the same settings
  (VecNormalize obs + reward, clip 10; Tanh 64x64 actor and critic; same env steps).
The machine is shared: the JSON records the load average before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for _sub in ("core", "plant", "training", "host"):
    sys.path.insert(0, str(ROOT / _sub))

import torch  # noqa: E402

from pdfs_train.config import PPOConfig, TaskConfig  # noqa: E402


def fresh_surrogate():
    """Table 1 experts (untrained weights: the cost does not depend on them)."""
    from pdfs_train.dataset import OUTPUT_FIELDS, STATE_FIELDS
    from pdfs_train.surrogate.model import ResidualMLP
    from pdfs_train.surrogate.partitioned import Expert, Surrogate, ZScore

    ns = len(STATE_FIELDS)
    torch.manual_seed(0)
    ex = [Expert(ResidualMLP(ns + 6, ns + 3), ZScore(torch.zeros(ns + 6), torch.ones(ns + 6)),
                 ZScore(torch.zeros(ns + 3), torch.full((ns + 3,), 0.01))) for _ in range(3)]
    s0 = np.zeros(ns, np.float32)
    lo = torch.tensor([-1, -1, -5, 0, 0.15, -1, -1, -5], dtype=torch.float32)
    hi = torch.tensor([1, 1, 5, 30, 1.5, 1, 1, 5], dtype=torch.float32)
    return Surrogate(ex, "partitioned", ns, 0.05, meta={"state_fields": list(STATE_FIELDS), "s0": s0.tolist(),
                                                         "output_fields": list(OUTPUT_FIELDS)}, state_lo=lo, state_hi=hi).eval()


def bench_surrogate(sur, n_envs: int, steps: int, repeats: int) -> float:
    from pdfs_train.envs.surrogate_env import SurrogateVecEnv

    env = SurrogateVecEnv(sur, n_envs, TaskConfig(), seed=0)
    env.reset_tensor()
    g = torch.Generator().manual_seed(0)
    acts = [torch.rand(n_envs, 3, generator=g) * 2 - 1 for _ in range(steps)]
    for a in acts[:3]:
        env.step_tensor(a)
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for a in acts:
            env.step_tensor(a)
        rates.append(n_envs * steps / (time.perf_counter() - t))
    return statistics.median(rates)


def bench_plant(n_fish: int, steps: int, repeats: int) -> float:
    from pdfs_train.envs.plant_env import PlantVecEnv

    env = PlantVecEnv(n_fish, TaskConfig(), seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(steps):
            env.step(rng.uniform(-1, 1, (n_fish, 3)))
        rates.append(n_fish * steps / (time.perf_counter() - t))
    return statistics.median(rates)


def bench_ppo(sur, cfg: PPOConfig, updates: int, repeats: int) -> dict:
    """Median env-steps/s over `repeats` fresh runs of `updates` updates (rollout + update),
    with the median rollout / update seconds per update and the kernel actually used."""
    from pdfs_train.envs.surrogate_env import SurrogateVecEnv
    from pdfs_train.ppo.trainer import PPO, PhaseLog

    rates, roll, upd, kernel = [], [], [], None
    for r in range(repeats):
        env = SurrogateVecEnv(sur, cfg.num_envs, TaskConfig(), seed=r)
        ppo = PPO(12, 3, cfg, torch.Generator().manual_seed(r))
        st = ppo.phase(env, cfg)
        kernel = st.kernel
        t = time.perf_counter()
        log = ppo.run_phase(st, updates * cfg.batch_size, PhaseLog("bench"))
        rates.append(log.env_steps / (time.perf_counter() - t))
        roll.append(log.rollout_seconds / log.updates)
        upd.append(log.update_seconds / log.updates)
    return {"rate": statistics.median(rates), "rollout_s": statistics.median(roll), "update_s": statistics.median(upd),
            "kernel": kernel}


def make_sb3_vecenv(sur, n_envs: int, seed: int):
    from stable_baselines3.common.vec_env import VecEnv

    from pdfs_train.envs.surrogate_env import SurrogateVecEnv

    class SurrogateSB3(VecEnv):
        def __init__(self):
            self.env = SurrogateVecEnv(sur, n_envs, TaskConfig(), seed=seed)
            super().__init__(n_envs, self.env.single_observation_space, self.env.single_action_space)
            self._a = None

        def reset(self):
            return self.env.reset_tensor().numpy()

        def step_async(self, actions):
            self._a = torch.as_tensor(np.asarray(actions), dtype=torch.float32)

        def step_wait(self):
            obs, r, term, trunc, fin = self.env.step_tensor(self._a)
            done = (term | trunc).numpy()
            infos = [{} for _ in range(n_envs)]
            for i in np.nonzero(done)[0]:
                infos[i] = {"terminal_observation": fin[i].numpy(), "TimeLimit.truncated": bool(trunc[i] and not term[i])}
            return obs.numpy(), r.numpy(), done, infos

        def close(self):
            pass

        def get_attr(self, attr_name, indices=None):
            return [None] * n_envs

        def set_attr(self, attr_name, value, indices=None):
            pass

        def env_method(self, method_name, *args, indices=None, **kw):
            return [None] * n_envs

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * n_envs

        def seed(self, seed=None):
            return [None] * n_envs

    return SurrogateSB3()


def bench_sb3(sur, cfg: PPOConfig, updates: int, repeats: int) -> float:
    from stable_baselines3 import PPO as SB3PPO
    from stable_baselines3.common.vec_env import VecNormalize

    rates = []
    for r in range(repeats):
        venv = VecNormalize(make_sb3_vecenv(sur, cfg.num_envs, r), norm_obs=True, norm_reward=True,
                            clip_obs=cfg.clip_obs, clip_reward=cfg.clip_reward, gamma=cfg.gamma)
        model = SB3PPO("MlpPolicy", venv, n_steps=cfg.num_steps, batch_size=cfg.minibatch_size, n_epochs=cfg.update_epochs,
                       learning_rate=cfg.lr, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_coef,
                       clip_range_vf=cfg.clip_coef if cfg.clip_vloss else None, ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef,
                       max_grad_norm=cfg.max_grad_norm, seed=r, device="cpu", verbose=0,
                       policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=torch.nn.Tanh,
                                          log_std_init=cfg.init_log_std, ortho_init=True))
        t = time.perf_counter()
        model.learn(total_timesteps=updates * cfg.batch_size)
        rates.append(updates * cfg.batch_size / (time.perf_counter() - t))
    return statistics.median(rates)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run, noisier)")
    ap.add_argument("--envs", type=int, default=8192, help="environments for the surrogate throughput")
    ap.add_argument("--surrogate", type=Path, default=None, help="a trained surrogate.pt (default: fresh Table 1 experts)")
    args = ap.parse_args(argv)
    rep = 2 if args.quick else 5
    from pdfs_train.surrogate.partitioned import Surrogate

    sur = Surrogate.load(args.surrogate) if args.surrogate else fresh_surrogate()
    load0 = os.getloadavg()
    torch.set_num_threads(2)
    s_rate = bench_surrogate(sur, args.envs, 10 if args.quick else 20, rep)
    p_rate = bench_plant(16, 3 if args.quick else 6, rep)
    torch.set_num_threads(1)
    cfg = PPOConfig.surrogate()
    updates = 3 if args.quick else 8
    ppo = bench_ppo(sur, cfg, updates, 1 if args.quick else 3)
    ppo_ag = bench_ppo(sur, dataclasses.replace(cfg, kernel="autograd"), updates, 1 if args.quick else 3)
    sb3_rate = bench_sb3(sur, cfg, 1 if args.quick else 2, 1 if args.quick else 2)
    ppo_rate = ppo["rate"]
    out = {
        "surrogate_cycle_steps_per_s": round(s_rate, 1),
        "plant_cycle_steps_per_s": round(p_rate, 2),
        "surrogate_vs_plant": round(s_rate / p_rate, 1),
        "ppo_env_steps_per_s": round(ppo_rate, 1),
        "sb3_ppo_env_steps_per_s": round(sb3_rate, 1),
        "ppo_vs_sb3": round(ppo_rate / sb3_rate, 2),
        "ppo_kernel": ppo["kernel"],
        "ppo_seconds_per_update": {"rollout": round(ppo["rollout_s"], 4), "update": round(ppo["update_s"], 4)},
        "ppo_autograd_kernel_env_steps_per_s": round(ppo_ag["rate"], 1),
        "ppo_autograd_kernel_seconds_per_update": {"rollout": round(ppo_ag["rollout_s"], 4), "update": round(ppo_ag["update_s"], 4)},
        "ppo_c_vs_autograd": round(ppo_rate / ppo_ag["rate"], 2),
        "settings": {"surrogate_envs": args.envs, "plant_fish": 16, "ppo": {k: getattr(cfg, k) for k in (
            "num_envs", "num_steps", "minibatch_size", "update_epochs", "lr", "kernel")},
            "torch_threads": {"surrogate": 2, "ppo": 1}, "repeats": rep, "surrogate_weights": str(args.surrogate or "fresh")},
        "targets": {"surrogate_cycle_steps_per_s": 100_000, "surrogate_vs_plant": 1000, "ppo_env_steps_per_s": 20_000},
        "loadavg_before": [round(x, 2) for x in load0], "loadavg_after": [round(x, 2) for x in os.getloadavg()],
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
