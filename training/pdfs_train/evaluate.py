"""Deployed performance on the task distribution, on the reference plant (the emulator's
plant), with and without flow perturbations: e_pos at the horizon, success rate
(e_pos < success_radius), COT = E / (m g D) (contracts.md 9: D the net displacement from the
start to x_T; null below 1 cm), for the policy (deterministic: the mean action, clipped), the
exported int8 policy as the board runs it (`policy_int8`: the NumPy int8 reference run on the
exported `policy.bin`, which the C kernel equals bit for bit; not onnxruntime, whose int8
kernels differ between CPUs unless the weights keep the 7-bit bound) and the fixed-gait and
PID baselines.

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


class Int8BoardController:
    """The exported blob (`policy.bin`) through `pdfs_core.artifacts.int8_reference`: the
    board's integer arithmetic (contracts.md 6), equal to `firmware/src/core/policy.c` by the
    export's C checks, and the same on every CPU (NumPy int64 matmul and float32 steps)."""

    def __init__(self, blob_path, name: str = "policy_int8"):
        from pdfs_core.artifacts import load_blob_file

        self.params = load_blob_file(blob_path).params
        self.name = name

    def reset(self, n: int) -> None:
        pass

    def __call__(self, obs: np.ndarray, new: np.ndarray) -> np.ndarray:
        from pdfs_core.artifacts import int8_reference

        return int8_reference.infer(self.params, np.asarray(obs, dtype=np.float32)).astype(np.float64)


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


def evaluate_all(ppo, cfg: TrainConfig, dataset_path=None, log=print, controllers=None, int8_blob=None) -> dict:
    """int8_blob: the exported policy.bin, evaluated as `policy_int8` (Int8BoardController)."""
    ctrls = [PolicyController(ppo)] if ppo is not None else []
    if int8_blob is not None:
        ctrls.append(Int8BoardController(int8_blob, "policy_int8"))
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


class CheckpointController:
    """The float policy of an export checkpoint (`pdfs-ckpt-1`), as `policy` evaluates it:
    the deployed module clamp(actor(clamp((obs - mean) * inv_std)), -1, 1) in torch."""

    def __init__(self, path, name: str = "policy"):
        from pdfs_train.export.checkpoint import load_checkpoint
        from pdfs_train.export.onnx_export import deploy_module

        self.module = deploy_module(load_checkpoint(path))
        self.name = name

    def reset(self, n: int) -> None:
        pass

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, new: np.ndarray) -> np.ndarray:
        return self.module(torch.as_tensor(np.asarray(obs, dtype=np.float32))).numpy().astype(np.float64)


def main(argv=None) -> int:
    """`python -m pdfs_train.evaluate --config full --checkpoint CKPT --blob NAME=policy.bin ...`:
    the evaluation of section 4 of docs/results.md for exported artifacts without a run folder
    (e.g. the int8 policy before and after a change of quantization, on the same tasks)."""
    import argparse
    import json
    import sys

    from pdfs_core.errors import PdfsError
    from pdfs_train.config import load_config

    parser = argparse.ArgumentParser(prog="python -m pdfs_train.evaluate", description=main.__doc__)
    parser.add_argument("--config", default="full", help="quick, full or a TOML file (its eval section is used)")
    parser.add_argument("--checkpoint", help="an export checkpoint, evaluated as 'policy' (float)")
    parser.add_argument("--blob", action="append", default=[], metavar="NAME=FILE",
                        help="a policy.bin, evaluated through the int8 reference as NAME (repeatable)")
    parser.add_argument("--json", action="store_true", help="the result document on stdout")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        cfg = load_config(args.config)
        ctrls = [CheckpointController(args.checkpoint)] if args.checkpoint else []
        for item in args.blob:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                raise PdfsError(f"--blob {item!r} is not NAME=FILE", hint="e.g. --blob policy_int8=models/policy.bin")
            ctrls.append(Int8BoardController(path, name))
        if not ctrls:
            raise PdfsError("nothing to evaluate", hint="pass --checkpoint and/or --blob NAME=FILE")
        from dataclasses import replace

        cfg = replace(cfg, eval=replace(cfg.eval, controllers=tuple(c.name for c in ctrls)))
        log = (lambda line: print(line, file=sys.stderr)) if args.json else print
        res = evaluate_all(None, cfg, log=log, controllers=ctrls)
    except PdfsError as exc:
        print(exc.render("evaluate"), file=sys.stderr)
        return exc.exit_code
    if args.json:
        print(json.dumps(res, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
