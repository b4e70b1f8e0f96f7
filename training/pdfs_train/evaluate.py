"""Deployed performance on the task distribution, on the reference plant (the emulator's
plant), with and without flow perturbations: e_pos at the horizon, success rate
(e_pos < success_radius), COT = E / (m g D) (contracts.md 9: D the net displacement from the
start to x_T; null below 1 cm), for the policy (deterministic: the mean action, clipped), the
exported int8 policy as the board runs it (`policy_int8.onnx` through onnxruntime, when the
export stage has run) and the fixed-gait and PID baselines.

Each condition runs `eval.episodes` fish at once, one trial each, with tasks drawn from a
seed the training never used (seed + eval.seed_offset); every controller sees the same tasks.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from pdfs_train.baselines import PID, FixedGait, SpeedMap
from pdfs_train.config import TrainConfig
from pdfs_train.envs.plant_env import PlantVecEnv


class PolicyController:
    name = "policy"

    def __init__(self, ppo):
        self.ppo = ppo

    def reset(self, n: int) -> None:
        pass

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, new: np.ndarray) -> np.ndarray:
        x = self.ppo.obs_norm(torch.as_tensor(obs, dtype=torch.float32))
        return self.ppo.agent.mean_action(x).clamp(-1, 1).numpy()


class OnnxController:
    """An exported policy (policy.onnx or the int8 policy_int8.onnx: raw obs in, action out,
    normalisation and clipping inside the graph) run by onnxruntime, as the host runs it."""

    def __init__(self, path, name: str):
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        self.sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        self.name = name

    def reset(self, n: int) -> None:
        pass

    def __call__(self, obs: np.ndarray, new: np.ndarray) -> np.ndarray:
        return self.sess.run(["action"], {"obs": obs.astype(np.float32)})[0].astype(np.float64)


def run_trials(controller, cfg: TrainConfig, flow: str, n: int, seed: int) -> list[dict]:
    """One trial per fish; returns the n episode records."""
    env = PlantVecEnv(n, cfg.task, seed=seed, flow=flow)
    obs, _ = env.reset()
    controller.reset(n)
    new = np.ones(n, bool)
    done_first = np.zeros(n, bool)
    records: list[dict | None] = [None] * n
    while not done_first.all():
        a = controller(obs, new)
        before = len(env.episodes)
        obs, _, term, trunc, _ = env.step(a)
        ended = term | trunc
        # the env appends records in index order of the fish that ended
        ended_idx = np.nonzero(ended)[0]
        for j, i in enumerate(ended_idx):
            if not done_first[i]:
                records[i] = env.episodes[before + j]
                done_first[i] = True
        new = ended
    return [r for r in records if r is not None]


def summarize(recs: list[dict], cfg: TrainConfig) -> dict:
    e = np.array([r["e_pos"] for r in recs])
    cots = [r["cot"] for r in recs if r.get("cot") is not None]
    return {"n": len(recs), "e_pos_mean": float(e.mean()), "e_pos_median": float(np.median(e)),
            "success_rate": float(np.mean([r["success"] for r in recs])),
            "cot_mean": float(np.mean(cots)) if cots else None, "cot_median": float(np.median(cots)) if cots else None,
            "energy_j_mean": float(np.mean([r["energy_j"] for r in recs])),
            "return_mean": float(np.mean([r["return"] for r in recs]))}


def evaluate_all(ppo, cfg: TrainConfig, dataset_path=None, log=print, controllers=None, int8_onnx=None) -> dict:
    ctrls = [PolicyController(ppo)] if ppo is not None else []
    if int8_onnx is not None:
        ctrls.append(OnnxController(int8_onnx, "policy_int8"))
    sm = None
    if dataset_path is not None:
        from pdfs_train.dataset import Dataset

        sm = SpeedMap.fit(Dataset.load(dataset_path))
        ctrls += [FixedGait(sm), PID(sm)]
    if controllers:
        ctrls += controllers
    wanted = set(cfg.eval.controllers)
    ctrls = [c for c in ctrls if c.name in wanted]
    out = {"conditions": {}, "speed_map": sm.to_dict() if sm else None, "episodes": cfg.eval.episodes,
           "seed": cfg.seed + cfg.eval.seed_offset}
    for flow in cfg.eval.flows:
        name = flow or "still"
        out["conditions"][name] = {}
        for c in ctrls:
            t0 = time.perf_counter()
            recs = run_trials(c, cfg, flow, cfg.eval.episodes, cfg.seed + cfg.eval.seed_offset)
            s = summarize(recs, cfg)
            s["seconds"] = round(time.perf_counter() - t0, 2)
            out["conditions"][name][c.name] = s
            log(f"evaluate [{name}] {c.name}: e_pos {s['e_pos_mean']:.3f} m, success {s['success_rate']:.2f}, "
                f"COT {s['cot_mean']}")
    return out
