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

`eval.tasks = "tank"` evaluates on the whole tank instead (envs/tank_tasks.py, the config's
`task.tank` settings, whatever distribution the policy was trained on): `eval.episodes_per_class`
tasks of each class (drawn from `np_rng(seed + seed_offset, "eval-tank-tasks")`, the same in
every condition and for every controller), run in batches of TANK_BATCH fish sorted by horizon
(so that few fish wait for the longest trial), traced; each condition and controller then has
its figures overall and per class (`by_class`), the abnormal-episode rates, the gust recovery
times and, against still water, the COT change (pdfs_train.deployment, docs/results.md 9).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from pdfs_train import deployment
from pdfs_train.baselines import PID, FixedGait, SpeedMap
from pdfs_train.config import TASK_CLASSES, TrainConfig
from pdfs_train.envs.plant_env import PlantVecEnv
from pdfs_train.seeding import derive_seed, np_rng

TANK_BATCH = 65
"""fish per plant batch in the whole-tank evaluation"""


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
    return _first_episodes(controller, PlantVecEnv(n, cfg.task, seed=seed, flow=flow), n)


def stratified_tank_tasks(task_cfg, per_class: int, rng):
    """(the whole-tank TaskConfig, `per_class` tasks of each class from rng, sorted by horizon)."""
    from dataclasses import replace

    from pdfs_train.envs.task import sample_tasks

    task = replace(task_cfg, distribution="tank")
    classes = np.repeat(np.arange(len(TASK_CLASSES)), per_class)
    tk = sample_tasks(len(classes), task, rng, classes=classes)
    order = np.argsort(tk["horizon"], kind="stable")
    return task, {k: v[order] for k, v in tk.items()}


def tank_eval_tasks(cfg: TrainConfig):
    """(the whole-tank TaskConfig, its stratified evaluation tasks sorted by horizon)."""
    return stratified_tank_tasks(cfg.task, cfg.eval.episodes_per_class,
                                 np_rng(cfg.seed + cfg.eval.seed_offset, "eval-tank-tasks"))


def batched_trials(controller, task, tasks: dict, flow: str, seed: int, name: str, batch: int = TANK_BATCH,
                   trace: bool = False):
    """The tasks' trials, one each in their order, on plants of `batch` fish (the batch from
    task b0 on plant seed derive_seed(seed, f"{name}-{b0}")); yields each batch's records."""
    n = len(tasks["horizon"])
    for b0 in range(0, n, batch):
        part = {k: v[b0:b0 + batch] for k, v in tasks.items()}
        m = len(part["horizon"])
        env = PlantVecEnv(m, task, seed=derive_seed(seed, f"{name}-{b0}"), flow=flow, trace=trace)
        env.queue_tasks(part)
        yield from _first_episodes(controller, env, m)


def run_tank_trials(controller, task, tasks: dict, flow: str, seed: int, batch: int = TANK_BATCH) -> list[dict]:
    """The tasks' trials (one each, in their order) with the deployment flags and gust
    recoveries added; the traces are dropped once used."""
    from pdfs_plant.flow import FlowSpec

    spec = FlowSpec.parse(flow)
    out = []
    for r in batched_trials(controller, task, tasks, flow, seed, "eval-tank-batch", batch, trace=True):
        r["flags"] = deployment.flags(r, task.success_radius)
        r["gust_recovery"] = deployment.gust_recoveries(r, spec)
        for k in ("trace", "speed"):
            r.pop(k, None)
        out.append(r)
    return out


def _first_episodes(controller, env: PlantVecEnv, n: int) -> list[dict]:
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


def summarize_tank(recs: list[dict], cfg: TrainConfig) -> dict:
    """`summarize` overall and per class, with the deployment figures."""
    s = summarize(recs, cfg)
    s.update(deployment.summarize_flags(recs))
    s["by_class"] = {}
    for i, name in enumerate(TASK_CLASSES):
        part = [r for r in recs if r.get("task_class") == i]
        if part:
            c = summarize(part, cfg)
            c.update(deployment.summarize_flags(part))
            c["success_se"] = float(np.sqrt(c["success_rate"] * (1 - c["success_rate"]) / len(part)))
            s["by_class"][name] = c
    return s


def evaluate_all(ppo, cfg: TrainConfig, dataset_path=None, log=print, controllers=None, int8_blob=None,
                 progress=None) -> dict:
    """int8_blob: the exported policy.bin, evaluated as `policy_int8` (Int8BoardController).
    `cfg.eval.tasks = "tank"`: the whole-tank evaluation (module docstring). progress: called
    with the document so far after each condition and controller (e.g. to save it)."""
    tank = cfg.eval.tasks == "tank"
    ctrls = [PolicyController(ppo)] if ppo is not None else []
    if int8_blob is not None:
        ctrls.append(Int8BoardController(int8_blob, "policy_int8"))
    sm = None
    if dataset_path is not None:
        from pdfs_train.dataset import Dataset

        sm = SpeedMap.fit(Dataset.load(dataset_path))
        ctrls += [FixedGait(sm, tank=tank), PID(sm, tank=tank)]
    if controllers:
        ctrls += controllers
    wanted = set(cfg.eval.controllers)
    ctrls = [c for c in ctrls if c.name in wanted]
    seed = cfg.seed + cfg.eval.seed_offset
    out = {"conditions": {}, "speed_map": sm.to_dict() if sm else None, "episodes": cfg.eval.episodes,
           "seed": seed, "tasks": cfg.eval.tasks}
    if tank:
        task, tasks = tank_eval_tasks(cfg)
        out["episodes"] = int(len(tasks["horizon"]))
        out["episodes_per_class"] = cfg.eval.episodes_per_class
        out["tank"] = {"size": list(task.tank.size), "margin": task.tank.margin, "classes": list(TASK_CLASSES)}
    kept: dict[tuple[str, str], list[dict]] = {}
    for flow in cfg.eval.flows:
        name = flow or "still"
        out["conditions"][name] = {}
        for c in ctrls:
            t0 = time.perf_counter()
            if tank:
                recs = run_tank_trials(c, task, tasks, flow, seed)
                s = summarize_tank(recs, cfg)
                s["records"] = [compact_record(r) for r in recs]
                kept[(name, c.name)] = recs
            else:
                recs = run_trials(c, cfg, flow, cfg.eval.episodes, seed)
                s = summarize(recs, cfg)
            s["seconds"] = round(time.perf_counter() - t0, 2)
            out["conditions"][name][c.name] = s
            extra = f", abnormal {s['abnormal_rate']:.2f}" if tank else ""
            log(f"evaluate [{name}] {c.name}: e_pos {s['e_pos_mean']:.3f} m, success {s['success_rate']:.2f}, "
                f"COT {s['cot_mean']}{extra}")
            if progress is not None:
                progress(out)
    if tank and "" in cfg.eval.flows:
        _cot_changes(out, kept, cfg)
    return out


def compact_record(r: dict) -> dict:
    """What a whole-tank trial keeps in the document (in task order: records of two runs of the
    same evaluation pair by position, `cot_changes`)."""
    return {"task_class": r.get("task_class"), "e_pos": r["e_pos"], "success": r["success"], "cot": r["cot"],
            "horizon": r["horizon"], "d0": r["d0"], "flags": {k: v for k, v in r["flags"].items() if k != "chatter_fraction"},
            "gust_recovery": r.get("gust_recovery", [])}


def cot_changes(doc: dict) -> None:
    """Fills in each perturbed condition's COT change against still water, overall and per
    class, from the documents' `records` (e.g. after merging runs made apart)."""
    conds = doc["conditions"]
    if "still" not in conds:
        return
    kept = {(cond, ctrl): m["records"] for cond, ctrls in conds.items() for ctrl, m in ctrls.items()
            if "records" in m and (cond == "still" or ctrl in conds["still"])}
    kept = {k: v for k, v in kept.items() if ("still", k[1]) in kept}
    _cot_changes(doc, kept, None)


def _cot_changes(out: dict, kept: dict, cfg: TrainConfig) -> None:
    """Each perturbed condition's COT change against still water, overall and per class."""
    for (cond, ctrl), recs in kept.items():
        if cond == "still":
            continue
        still = kept[("still", ctrl)]
        s = out["conditions"][cond][ctrl]
        s["cot_change_vs_still"], s["cot_pairs"] = deployment.cot_change(recs, still)
        for i, name in enumerate(TASK_CLASSES):
            a = [r for r in recs if r.get("task_class") == i]
            b = [r for r in still if r.get("task_class") == i]
            if name in s["by_class"]:
                s["by_class"][name]["cot_change_vs_still"], s["by_class"][name]["cot_pairs"] = deployment.cot_change(a, b)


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
    from pathlib import Path

    from pdfs_core.errors import PdfsError
    from pdfs_train.config import ConfigError, load_config

    parser = argparse.ArgumentParser(prog="python -m pdfs_train.evaluate", description=main.__doc__)
    parser.add_argument("--config", default="full", help="quick, full or a TOML file (its eval section is used)")
    parser.add_argument("--checkpoint", help="an export checkpoint, evaluated as 'policy' (float)")
    parser.add_argument("--blob", action="append", default=[], metavar="NAME=FILE",
                        help="a policy.bin, evaluated through the int8 reference as NAME (repeatable)")
    parser.add_argument("--dataset", help="a run's dataset.npz: also evaluate the fixed-gait and PID baselines "
                                          "(their speed map is fitted on it)")
    parser.add_argument("--tasks", choices=("train", "tank"), help="override eval.tasks (tank: the whole tank, per class)")
    parser.add_argument("--episodes-per-class", type=int, help="override eval.episodes_per_class")
    parser.add_argument("--flows", help="override eval.flows: FlowSpec strings separated by ';' ('' = still water)")
    parser.add_argument("--controllers", help="keep only these controllers (comma-separated names)")
    parser.add_argument("--partial", metavar="FILE", help="write the document so far to FILE after each condition and "
                                                          "controller (a long run keeps what it has finished)")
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
        if not ctrls and not args.dataset:
            raise PdfsError("nothing to evaluate", hint="pass --checkpoint, --blob NAME=FILE and/or --dataset FILE")
        from dataclasses import replace

        names = tuple(c.name for c in ctrls) + (("fixed_gait", "pid") if args.dataset else ())
        if args.controllers:
            keep = tuple(x.strip() for x in args.controllers.split(","))
            unknown = sorted(set(keep) - set(names))
            if unknown:
                raise PdfsError(f"--controllers names {', '.join(unknown)}, which is not evaluated here",
                                hint=f"choose from {', '.join(names)}")
            names = keep
        ev = replace(cfg.eval, controllers=names)
        if args.tasks:
            ev = replace(ev, tasks=args.tasks)
        if args.episodes_per_class is not None:
            ev = replace(ev, episodes_per_class=args.episodes_per_class)
        if args.flows is not None:
            ev = replace(ev, flows=tuple(f.strip() for f in args.flows.split(";")))
        cfg = replace(cfg, eval=ev).validate()
        if args.dataset and not Path(args.dataset).is_file():
            raise PdfsError(f"--dataset {args.dataset} does not exist", hint="a run's dataset.npz (pdfs train dataset)")
        log = (lambda line: print(line, file=sys.stderr)) if args.json else print
        def save(doc):
            Path(args.partial).write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")

        res = evaluate_all(None, cfg, dataset_path=args.dataset, log=log, controllers=ctrls,
                           progress=save if args.partial else None)
    except PdfsError as exc:
        print(exc.render("evaluate"), file=sys.stderr)
        return exc.exit_code
    except ConfigError as exc:
        print(f"evaluate: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(res, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
