"""The PD-FS pipeline: dataset -> surrogate -> pretrain (PPO stage 1, surrogate) -> refine
(PPO stage 2, Algorithm 2 on the reference plant) -> export -> evaluate.

Every stage reads what earlier stages left in the run directory DIR and writes:
  dataset.npz                      `pdfs_train.dataset` (schema pdfs-dataset-1)
  surrogate.pt                     the partitioned surrogate (+ surrogate_global_mlp.pt,
                                   surrogate_global_resmlp.pt for the ablation)
  policy_pretrain.pt               checkpoint pdfs-ckpt-1 after stage 1
  policy_refine.pt                 checkpoint after stage 2 (the policy to export)
  export/                          policy.onnx, int8 model, blob, header, vectors, manifest
  report.json                      figures of every stage run so far (merged), the config,
                                   the artifacts with their SHA-256
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from pdfs_train.config import TrainConfig

STAGE_ORDER = ("dataset", "surrogate", "pretrain", "refine", "export", "evaluate")
REPORT_SCHEMA = "pdfs-train-report-1"


class PipelineError(RuntimeError):
    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message)
        self.hint = hint


def git_rev() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).resolve().parent, timeout=10)
        rev = out.stdout.strip()
        if rev:
            dirty = subprocess.run(["git", "status", "--porcelain", "--", "training"], capture_output=True, text=True,
                                   cwd=Path(__file__).resolve().parent, timeout=10).stdout.strip()
            return rev + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return "unknown"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class Run:
    def __init__(self, cfg: TrainConfig, out: Path, log, pool=None):
        from pdfs_train.workers import SerialPool

        self.cfg, self.out, self.log = cfg, Path(out), log
        self.pool = pool or SerialPool()
        self.out.mkdir(parents=True, exist_ok=True)
        self.report_path = self.out / "report.json"
        self.report = json.loads(self.report_path.read_text()) if self.report_path.exists() else {}
        self.report.setdefault("schema", REPORT_SCHEMA)
        self.report.setdefault("stages", {})
        self.report.setdefault("artifacts", {})
        self.report["config"] = cfg.to_dict()
        self.report["git_rev"] = git_rev()
        self.pending: list = []   # (stage, what, submitted at, pool handle): see join_pending
        self.early_eval: dict = {}  # (flow, controller) -> (inputs digest, pool handle): submit_evaluation

    def path(self, name: str) -> Path:
        return self.out / name

    def need(self, name: str, stage: str) -> Path:
        p = self.path(name)
        if not p.exists():
            raise PipelineError(f"{p} is missing", hint=f"run `pdfs train {stage} --out {self.out}` first")
        return p

    def artifact(self, name: str) -> None:
        p = self.path(name)
        self.report["artifacts"][name] = {"sha256": _sha256(p), "bytes": p.stat().st_size}

    def save(self) -> None:
        tmp = self.report_path.with_name(".report.json.tmp")
        tmp.write_text(json.dumps(_jsonable(self.report), indent=1, allow_nan=False))
        os.replace(tmp, self.report_path)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


# ---- stages ------------------------------------------------------------------------------

def stage_dataset(run: Run) -> dict:
    from pdfs_train.dataset import record

    t0 = time.perf_counter()
    ds = record(run.cfg, log=run.log, pool=run.pool)
    ds.save(run.path("dataset.npz"))
    run.artifact("dataset.npz")
    E, K = ds.action.shape[:2]
    return {"episodes": E, "transitions": E * K, "cycles": E * K, "env_steps": E * K,
            "mode_counts": ds.mode_counts(run.cfg.surrogate.mode_tol),
            "split_episodes": {n: int(len(ds.split_indices(n))) for n in ("train", "val", "test")},
            "flows": sorted(set(ds.flow.tolist())), "seconds": round(time.perf_counter() - t0, 2)}


def stage_surrogate(run: Run) -> dict:
    """The partitioned surrogate (what the next stages read), its three experts fitted as one
    stacked model; the global baselines (ablation, `surrogate.global_baselines`) go to the pool
    as one task (`train.fit_baselines`) that runs beside the next stages on a second worker and
    is gathered at the end of the run (`join_pending`); with one worker it runs there too."""
    import torch

    from pdfs_train.dataset import Dataset
    from pdfs_train.surrogate.train import fit_baselines, report, train_all

    t0 = time.perf_counter()
    scfg = run.cfg.surrogate
    ds = Dataset.load(run.need("dataset.npz", "dataset"))
    meta = {"s0": ds.s0.tolist(), "config": run.cfg.to_dict()}
    if scfg.global_baselines:
        run.pending.append(("surrogate", "baselines", time.perf_counter(),
                            run.pool.submit(fit_baselines, (ds, scfg, run.cfg.seed, meta))))
    threads = torch.get_num_threads()
    torch.set_num_threads(scfg.threads)
    try:
        models, fits = train_all(ds, scfg, run.cfg.seed, kinds=("partitioned",), log=run.log)
    finally:
        torch.set_num_threads(threads)
    models["partitioned"].meta.update(meta)
    models["partitioned"].save(run.path("surrogate.pt"))
    run.artifact("surrogate.pt")
    res = {"summary": {}, "detail": {}}
    _surrogate_figures(run, res, report(models, ds, scfg), fits)
    res["seconds"] = round(time.perf_counter() - t0, 2)
    if scfg.global_baselines:
        res["baselines"] = {"pending": True}
    del torch
    return res


def _surrogate_figures(run: Run, res: dict, acc: dict, fits: dict) -> None:
    """Merges the figures of some kinds into the surrogate stage's `res` and its curves file."""
    for kind in acc:
        acc[kind]["fit"] = {k: {kk: vv for kk, vv in v.items() if kk != "history"} for k, v in fits[kind].items()}
        res["detail"][kind] = acc[kind]
        res["summary"][kind] = {
            "r2_train": {m: acc[kind]["train"][m]["r2"] for m in ("const", "up", "down", "all")},
            "r2_test": {m: acc[kind]["test"][m]["r2"] for m in ("const", "up", "down", "all")},
            "mae_test": {m: acc[kind]["test"][m]["mae"] for m in ("const", "up", "down", "all")},
            "drift_test": {k: {"pos_m": v["pos_m"], "yaw_deg": v["yaw_deg"], "state_z": v["state_z"]}
                           for k, v in acc[kind]["drift_test"].items()}}
    path = run.path("surrogate_curves.json")
    curves = json.loads(path.read_text()) if path.exists() and "partitioned" not in fits else {}
    curves.update({kind: {k: v["history"] for k, v in fits[kind].items()} for kind in fits})
    path.write_text(json.dumps(_jsonable(curves)))
    run.artifact("surrogate_curves.json")


def _join_surrogate_baselines(run: Run, res: dict, t_submit: float) -> None:
    import torch

    from pdfs_train.surrogate.train import BASELINE_KINDS

    st = run.report["stages"]["surrogate"]
    for kind in BASELINE_KINDS:
        name = f"surrogate_{kind}.pt"
        torch.save(res["state"][kind], run.path(name))
        run.artifact(name)
    _surrogate_figures(run, st, res["acc"], res["fits"])
    st["baselines"] = {"kinds": list(BASELINE_KINDS), "fit_s": res["seconds"],
                       "gathered_after_s": round(time.perf_counter() - t_submit, 2),
                       "where": f"a {run.pool.kind} task beside the stages after the surrogate"}


def join_pending(run: Run) -> None:
    """Gathers the tasks that ran beside the stages (the surrogate's global baselines) and
    merges their figures into the report."""
    from pdfs_train import tblog

    while run.pending:
        stage, what, t_submit, handle = run.pending.pop(0)
        run.log(f"== gathering the {stage} stage's {what}")
        res = run.pool.result(handle)
        if (stage, what) == ("surrogate", "baselines"):
            _join_surrogate_baselines(run, res, t_submit)
            tblog.write_stage(run.out, "surrogate", run.report["stages"]["surrogate"], run.path("surrogate_curves.json"))
        run.save()


def _make_ppo(cfg: TrainConfig):
    from pdfs_train.ppo.trainer import PPO
    from pdfs_train.seeding import torch_gen

    return PPO(12, 3, cfg.ppo, torch_gen(cfg.seed, "ppo"))


def save_policy(run: Run, ppo, stage: str, name: str) -> None:
    ck = ppo.checkpoint_dict(run.cfg.to_dict(), run.cfg.seed, stage, run.report["git_rev"])
    try:
        from pdfs_train.export.checkpoint import save_checkpoint
    except ImportError:
        save_checkpoint = None
    if save_checkpoint is not None:
        save_checkpoint(run.path(name), ck["actor"], ck["log_std"], ck["critic"], ck["obs_rms"], ck["config"],
                        seed=ck["seed"], stage=stage, git_rev=ck["git_rev"])
    else:
        import torch

        tmp = run.path(name + ".tmp")
        torch.save(ck, tmp)
        os.replace(tmp, run.path(name))
    run.artifact(name)


def load_policy(run: Run, name: str, stage: str):
    import torch

    ppo = _make_ppo(run.cfg)
    ck = torch.load(run.need(name, stage), map_location="cpu", weights_only=False)
    if ck.get("format") != "pdfs-ckpt-1":
        raise PipelineError(f"{run.path(name)} is not a pdfs-ckpt-1 checkpoint")
    ppo.load_checkpoint_dict(ck)
    return ppo


def _tail_mean(curve: list[dict], key: str, n: int = 5):
    vals = [c[key] for c in curve if c.get(key) is not None]
    return float(np.mean(vals[-n:])) if vals else None


def stage_pretrain(run: Run) -> dict:
    import torch

    from pdfs_train.envs.surrogate_env import SurrogateVecEnv
    from pdfs_train.ppo.trainer import PhaseLog
    from pdfs_train.seeding import derive_seed
    from pdfs_train.surrogate.partitioned import Surrogate

    cfg = run.cfg
    torch.set_num_threads(1)
    sur = Surrogate.load(run.need("surrogate.pt", "surrogate"))
    env = SurrogateVecEnv(sur, cfg.ppo.num_envs, cfg.task, cfg.obs_noise, seed=derive_seed(cfg.seed, "pretrain-env"),
                          flow=cfg.surrogate_flow)
    ppo = _make_ppo(cfg)
    init = None
    if cfg.init_policy:
        src = Path(cfg.init_policy)
        if not src.is_file():
            raise PipelineError(f"init_policy {src} is missing",
                                hint="a policy checkpoint (policy_pretrain.pt or policy_refine.pt of a run), or \"\"")
        ck = torch.load(src, map_location="cpu", weights_only=False)
        if not isinstance(ck, dict) or ck.get("format") != "pdfs-ckpt-1":
            raise PipelineError(f"init_policy {src} is not a pdfs-ckpt-1 checkpoint",
                                hint="a run's policy_pretrain.pt or policy_refine.pt")
        ppo.load_checkpoint_dict(ck)
        init = {"path": str(src), "sha256": _sha256(src), "stage": ck.get("stage")}
        run.log(f"pretrain: starting from {src} (sha256 {init['sha256'][:12]}, stage {init['stage']})")
    st = ppo.phase(env, cfg.ppo)
    log = PhaseLog("pretrain")
    every = max(1, math.ceil(cfg.ppo.total_steps / cfg.ppo.batch_size) // 20)

    def cb(e):
        if e["env_steps"] // cfg.ppo.batch_size % every == 0:
            run.log(f"pretrain: {e['env_steps']} steps, {e['seconds']:.0f} s, return {e['ep_return']}, "
                    f"e_pos {e['ep_e_pos']}, success {e['ep_success']}")

    ppo.run_phase(st, cfg.ppo.total_steps, log, callback=cb)
    save_policy(run, ppo, "pretrain", "policy_pretrain.pt")
    return {"env_steps": log.env_steps, "seconds": round(log.seconds, 2), "init_policy": init,
            "env_steps_per_s": round(log.env_steps / max(log.seconds, 1e-9), 1),
            "return_final": _tail_mean(log.curve, "ep_return"), "e_pos_final": _tail_mean(log.curve, "ep_e_pos"),
            "success_final": _tail_mean(log.curve, "ep_success"), "return_first": _head(log.curve, "ep_return"),
            "curve": log.curve, "phase": log.to_dict() | {"curve": None}}


def _head(curve, key, n=3):
    vals = [c[key] for c in curve if c.get(key) is not None]
    return float(np.mean(vals[:n])) if vals else None


def stage_refine(run: Run) -> dict:
    """Algorithm 2: rounds of K surrogate PPO updates then N_c plant cycles of fine-tuning."""
    import torch

    from pdfs_train.envs.plant_env import PlantVecEnv
    from pdfs_train.envs.surrogate_env import SurrogateVecEnv
    from pdfs_train.ppo.trainer import PhaseLog, episode_summary
    from pdfs_train.seeding import derive_seed
    from pdfs_train.surrogate.partitioned import Surrogate

    cfg, rc = run.cfg, run.cfg.refine
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    ppo = load_policy(run, "policy_pretrain.pt", "pretrain")
    sur = Surrogate.load(run.need("surrogate.pt", "surrogate"))
    s_env = SurrogateVecEnv(sur, cfg.ppo.num_envs, cfg.task, cfg.obs_noise, seed=derive_seed(cfg.seed, "refine-sur-env"),
                            flow=cfg.surrogate_flow)
    flows = list(rc.flows) if tuple(rc.flows) != ("",) else None   # None: task.flow for every fish
    if rc.plant_shards > 1:
        from pdfs_train.envs.sharded_plant_env import ShardedPlantVecEnv

        p_env = ShardedPlantVecEnv(cfg.ppo_refine.num_envs, cfg.task, derive_seed(cfg.seed, "refine-plant-env"),
                                   flows, rc.plant_shards, pool=run.pool)
    else:
        p_env = PlantVecEnv(cfg.ppo_refine.num_envs, cfg.task, seed=derive_seed(cfg.seed, "refine-plant-env"),
                            flow=flows)
    st_s = ppo.phase(s_env, cfg.ppo) if rc.k_surrogate_iters > 0 else None
    st_p = ppo.phase(p_env, cfg.ppo_refine)
    log_s, log_p = PhaseLog("refine-surrogate"), PhaseLog("refine-plant")
    plant_updates_per_round = max(1, math.ceil(rc.plant_steps / cfg.ppo_refine.batch_size)) if rc.plant_steps else 0
    total_plant_updates = plant_updates_per_round * rc.rounds
    rounds = []
    for k in range(rc.rounds):
        if st_s is not None:
            ppo.run_phase(st_s, rc.k_surrogate_iters * cfg.ppo.batch_size, log_s,
                          total_updates=rc.k_surrogate_iters * rc.rounds)
        n0 = len(log_p.curve)
        ppo.run_phase(st_p, rc.plant_steps, log_p, total_updates=total_plant_updates,
                      callback=lambda e: e.update(wall_s=round(time.perf_counter() - t0, 2)))
        seg = log_p.curve[n0:]
        rounds.append({"round": k + 1, "plant_env_steps": log_p.env_steps,
                       "plant_return": _mean_of(seg, "ep_return"), "plant_e_pos": _mean_of(seg, "ep_e_pos"),
                       "plant_success": _mean_of(seg, "ep_success"),
                       "surrogate_return": _tail_mean(log_s.curve, "ep_return", 2) if log_s.curve else None,
                       "wall_s": round(time.perf_counter() - t0, 2)})
        run.log(f"refine round {k + 1}/{rc.rounds}: plant return {rounds[-1]['plant_return']}, "
                f"e_pos {rounds[-1]['plant_e_pos']}, success {rounds[-1]['plant_success']}, "
                f"{time.perf_counter() - t0:.0f} s")
    if rc.plant_shards > 1:
        p_env.close()          # the shards' Ray actors
    save_policy(run, ppo, "refine", "policy_refine.pt")
    pre_report = run.report["stages"].get("pretrain", {})
    r_sur = pre_report.get("return_final")
    r_cfd0 = next((c["ep_return"] for c in log_p.curve if c.get("ep_return") is not None), None)
    transfer = None
    if r_sur is not None and r_cfd0 is not None and r_sur != 0:
        transfer = {"R_sur": r_sur, "R_plant_first": r_cfd0, "drop": (r_sur - r_cfd0) / abs(r_sur),
                    "R_plant_last": rounds[-1]["plant_return"] if rounds else None,
                    "relative_first": r_cfd0 / r_sur if r_sur > 0 else None,
                    "relative_last": (rounds[-1]["plant_return"] / r_sur) if rounds and r_sur > 0 and rounds[-1]["plant_return"] is not None else None}
    return {"rounds": rounds, "transfer": transfer,
            "plant_env_steps": log_p.env_steps, "surrogate_env_steps": log_s.env_steps,
            "plant_seconds": round(log_p.seconds, 2), "surrogate_seconds": round(log_s.seconds, 2),
            "seconds": round(time.perf_counter() - t0, 2), "plant_curve": log_p.curve,
            "surrogate_curve": log_s.curve, "return_final": rounds[-1]["plant_return"] if rounds else None,
            "episodes_summary_last_round": episode_summary([])}


def _mean_of(seg, key):
    vals = [c[key] for c in seg if c.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def first_reaching(curve: list[dict], criterion: float, min_episodes: int = 8):
    """The first update whose finished episodes reach the success criterion."""
    for c in curve:
        if c.get("ep_success") is not None and c.get("episodes", 0) >= min_episodes and c["ep_success"] >= criterion:
            return c
    return None


def pdfs_time_to_criterion(report: dict, criterion: float) -> dict:
    st = report["stages"]
    before = sum(st[s]["wall_s"] for s in ("dataset", "surrogate", "pretrain") if s in st)
    hit = first_reaching(st.get("refine", {}).get("plant_curve", []), criterion)
    plant_steps = st.get("dataset", {}).get("transitions", 0)
    out = {"criterion_success": criterion, "reached": hit is not None,
           "surrogate_env_steps": st.get("pretrain", {}).get("env_steps", 0),
           "dataset_plant_cycles": plant_steps, "wall_s_before_refine": round(before, 1)}
    if hit is not None:
        out.update(wall_s=round(before + hit["wall_s"], 1), plant_env_steps=plant_steps + hit["env_steps"],
                   refine_plant_steps=hit["env_steps"])
    return out


def stage_plant_only(run: Run) -> dict:
    """PPO from scratch on the reference plant (stage-1 hyperparameters, 2048 steps per
    update), until the success criterion or the step budget: the CFD-only column of Table 2."""
    import dataclasses

    import torch

    from pdfs_train.envs.plant_env import PlantVecEnv
    from pdfs_train.ppo.trainer import PPO, PhaseLog
    from pdfs_train.seeding import derive_seed, torch_gen

    cfg, cc = run.cfg, run.cfg.compare
    torch.set_num_threads(1)
    n_env = cc.plant_only_envs
    pcfg = dataclasses.replace(cfg.ppo, num_envs=n_env, num_steps=max(1, cfg.ppo.batch_size // n_env),
                               total_steps=cc.plant_only_steps)
    env = PlantVecEnv(n_env, cfg.task, seed=derive_seed(cfg.seed, "plant-only-env"))
    ppo = PPO(12, 3, pcfg, torch_gen(cfg.seed, "plant-only-ppo"))
    st = ppo.phase(env, pcfg)
    log = PhaseLog("plant-only")
    t0 = time.perf_counter()
    n_up = max(1, math.ceil(cc.plant_only_steps / pcfg.batch_size))
    hit = None
    for _ in range(n_up):
        ppo.run_phase(st, pcfg.batch_size, log, total_updates=n_up,
                      callback=lambda e: e.update(wall_s=round(time.perf_counter() - t0, 2)))
        e = log.curve[-1]
        run.log(f"plant-only: {e['env_steps']} steps, {e['wall_s']:.0f} s, return {e['ep_return']}, success {e['ep_success']}")
        # partial figures after every update: a run stopped early still reports how far it got
        run.report["stages"]["plant_only"] = {"partial": True, "criterion_success": cc.criterion_success,
                                              "env_steps": log.env_steps, "seconds": round(time.perf_counter() - t0, 2),
                                              "curve": log.curve}
        run.save()
        if hit is None and first_reaching([e], cc.criterion_success):
            hit = e
            break
    save_policy(run, ppo, "plant_only", "policy_plant_only.pt")
    res = {"criterion_success": cc.criterion_success, "reached": hit is not None, "budget_steps": cc.plant_only_steps,
           "env_steps": log.env_steps, "seconds": round(time.perf_counter() - t0, 2), "curve": log.curve,
           "ppo": dataclasses.asdict(pcfg)}
    if hit is not None:
        res.update(wall_s_to_criterion=hit["wall_s"], env_steps_to_criterion=hit["env_steps"])
    if "refine" in run.report["stages"]:
        res["pdfs"] = pdfs_time_to_criterion(run.report, cc.criterion_success)
    return res


def stage_export(run: Run) -> dict:
    ck = run.need("policy_refine.pt", "refine")
    try:
        from pdfs_train.export.pipeline import ExportOptions, export
    except ImportError as exc:
        raise PipelineError(f"the export code is not available ({exc})",
                            hint="pdfs_train.export is the export engineer's; update the checkout") from None
    out = run.path("export")
    rep = export(ck, ExportOptions(out_dir=out, seed=run.cfg.seed, command=f"pdfs train export --out {run.out}",
                                   log=run.log))
    for f in sorted(out.iterdir()):
        if f.is_file():
            run.artifact(f"export/{f.name}")
    return {"export": rep}


def evaluate_condition(cfg_dict: dict, policy: bytes | None, dataset: bytes | None, int8_blob: bytes | None,
                       flow: str, controller: str | None = None) -> dict:
    """One evaluation condition (`evaluate.evaluate_all` with eval.flows = (flow,)), of one
    controller when `controller` names it (of every one in eval.controllers otherwise): a pure
    function of its arguments (the bytes of the policy checkpoint, the dataset and the int8
    blob: a worker needs no shared disk), so that the pieces run as independent pool tasks
    and give what one process gives (each controller's trials draw from the evaluation's own
    seed, whatever else runs)."""
    import dataclasses
    import io
    import tempfile

    import torch

    from pdfs_train.evaluate import evaluate_all

    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True, warn_only=True)
    cfg = TrainConfig.from_dict(cfg_dict)
    ev = dataclasses.replace(cfg.eval, flows=(flow,))
    if controller is not None:
        ev = dataclasses.replace(ev, controllers=(controller,))
    cfg = dataclasses.replace(cfg, eval=ev)
    ppo = None
    if policy is not None:
        ppo = _make_ppo(cfg)
        ppo.load_checkpoint_dict(torch.load(io.BytesIO(policy), map_location="cpu", weights_only=False))
    with tempfile.TemporaryDirectory() as tmp:
        blob = ds = None
        if int8_blob is not None:
            blob = Path(tmp) / "policy.bin"
            blob.write_bytes(int8_blob)
        if dataset is not None:
            ds = Path(tmp) / "dataset.npz"
            ds.write_bytes(dataset)
        return evaluate_all(ppo, cfg, dataset_path=ds, log=lambda *_: None, int8_blob=blob)


EVAL_NEEDS = {"policy": "policy", "policy_int8": "int8", "fixed_gait": "dataset", "pid": "dataset"}
"""What each evaluated controller reads besides the config: the float policy's checkpoint, the
export's policy.bin, or the dataset (the baselines' speed map is fitted on it)."""


def _eval_policy_name(run: Run) -> str:
    return "policy_refine.pt" if run.path("policy_refine.pt").exists() else "policy_pretrain.pt"


def _eval_inputs(run: Run) -> dict:
    """What the evaluation's controllers read (EVAL_NEEDS' kinds), each file read and hashed
    once: kind -> (bytes, sha256 of config + bytes); a kind whose file is not in the run (no
    export: no policy_int8) is left out."""
    srcs = {"policy": run.path(_eval_policy_name(run)), "int8": run.path("export") / "policy.bin",
            "dataset": run.path("dataset.npz")}
    cfg_json = json.dumps(run.cfg.to_dict(), sort_keys=True).encode()
    out = {}
    for kind, src in srcs.items():
        if src.exists():
            data = src.read_bytes()
            out[kind] = (data, hashlib.sha256(cfg_json + kind.encode() + data).hexdigest())
    return out


def _eval_job(run: Run, inputs: dict, flow: str, ctrl: str):
    """(args of `evaluate_condition`, digest of what they read) for one controller in one
    condition, or None when its input is not in the run (`_eval_inputs`)."""
    need = EVAL_NEEDS[ctrl]
    if need not in inputs:
        return None
    data, digest = inputs[need]
    args = (run.cfg.to_dict(), data if need == "policy" else None, data if need == "dataset" else None,
            data if need == "int8" else None, flow, ctrl)
    return args, f"{digest}:{flow}:{ctrl}"


def submit_evaluation(run: Run, controllers) -> list[str]:
    """Starts the evaluation of `controllers` (those of eval.controllers whose inputs exist) on
    the pool now, to run beside the stages still to come (`all` starts the baselines after the
    surrogate and the float policy after the refinement, while the export runs); the
    evaluation stage takes each result whose inputs are still the same and runs the rest. On
    the serial pool a submitted piece runs when the stage asks for it: the figures never
    depend on when a piece ran."""
    started = []
    inputs = _eval_inputs(run)
    for ctrl in controllers:
        if ctrl not in run.cfg.eval.controllers:
            continue
        for flow in run.cfg.eval.flows:
            job = _eval_job(run, inputs, flow, ctrl)
            if job is None or (flow, ctrl) in run.early_eval:
                continue
            args, digest = job
            run.early_eval[(flow, ctrl)] = (digest, run.pool.submit(evaluate_condition, args))
            started.append(ctrl)
    return sorted(set(started))


def stage_evaluate(run: Run) -> dict:
    """The evaluation as independent pool tasks, one per condition (flow) and controller
    (`--workers 2`: two at once), some of them already started beside the earlier stages
    (`submit_evaluation`); the figures are the same on any number of workers and whenever a
    piece ran (each with the evaluation's own seed, as `evaluate_all` runs them one after
    another)."""
    from pdfs_train.evaluate import cot_changes

    name = _eval_policy_name(run)
    run.need(name, "refine")
    load_policy(run, name, "refine")                 # the checkpoint is one: fail here, not in a task
    jobs, early = [], {}
    inputs = _eval_inputs(run)
    for flow in run.cfg.eval.flows:
        for ctrl in run.cfg.eval.controllers:
            job = _eval_job(run, inputs, flow, ctrl)
            if job is None:
                continue
            args, digest = job
            got = run.early_eval.pop((flow, ctrl), None)
            if got is not None and got[0] == digest:
                early[(flow, ctrl)] = got[1]
            else:
                jobs.append(((flow, ctrl), args))
    run.early_eval.clear()
    got = dict(run.pool.imap_unordered(evaluate_condition, jobs))
    for key, handle in early.items():
        got[key] = run.pool.result(handle)
    res = None
    for flow in run.cfg.eval.flows:
        for ctrl in run.cfg.eval.controllers:
            part = got.get((flow, ctrl))
            if part is None:
                continue
            if res is None or (res.get("speed_map") is None and part.get("speed_map") is not None):
                res = {k: v for k, v in part.items() if k != "conditions"} | {"conditions": (res or {}).get("conditions", {})}
            for cname, s in part["conditions"].items():
                res["conditions"].setdefault(cname, {}).update(s)
    if res is None:
        raise PipelineError("nothing to evaluate: none of eval.controllers has what it reads in the run",
                            hint=f"eval.controllers = {list(run.cfg.eval.controllers)}; run the stages before")
    if res.get("tasks") == "tank":
        cot_changes(res)
    for cname, s in res["conditions"].items():
        for ctrl, f in s.items():
            run.log(f"evaluate [{cname}] {ctrl}: e_pos {f['e_pos_mean']:.3f} m, success {f['success_rate']:.2f}, "
                    f"COT {f['cot_mean']}")
    res["policy"] = name
    return res


EVAL_EARLY = {"surrogate": ("fixed_gait", "pid"), "refine": ("policy",)}
"""In `all`: the controllers whose evaluation starts when a stage is done (what they read is
there), beside the stages that follow: the baselines beside stage 1 (which has one core), the
float policy beside the export."""

_tb_noted: list = []

STAGES = {"dataset": stage_dataset, "surrogate": stage_surrogate, "pretrain": stage_pretrain,
          "refine": stage_refine, "export": stage_export, "evaluate": stage_evaluate,
          "plant_only": stage_plant_only}


def run_stage(stage: str, cfg: TrainConfig, out, log=print, pool=None) -> dict:
    """Runs `stage` (or `all`) in `out`; `pool` (`pdfs_train.workers`) takes the pieces that
    split over workers (the dataset's groups of episodes, the refinement's plant shards); the
    results do not depend on it."""
    from pdfs_train import tblog
    from pdfs_train.seeding import seed_everything

    if stage != "all" and stage not in STAGES:
        raise PipelineError(f"unknown stage '{stage}'", hint=f"stages: {', '.join(STAGE_ORDER)}, all")
    cfg.validate()
    seed_everything(cfg.seed, threads=cfg.torch_threads)
    run = Run(cfg, Path(out), log, pool)
    todo = list(STAGE_ORDER) if stage == "all" else [stage]
    ran = []
    for s in todo:
        log(f"== stage {s} ({cfg.name}, seed {cfg.seed}) -> {run.out}")
        t0 = time.perf_counter()
        res = STAGES[s](run)
        res["wall_s"] = round(time.perf_counter() - t0, 2)
        run.report["stages"][s] = res
        if not tblog.write_stage(run.out, s, res, run.path("surrogate_curves.json")) and not _tb_noted:
            _tb_noted.append(True)
            log("tensorboard is not installed: no event files (pip install -e '.[train]')")
        if s == "refine":
            run.report["pdfs_time_to_criterion"] = pdfs_time_to_criterion(run.report, cfg.compare.criterion_success)
        if "evaluate" in todo[todo.index(s) + 1:] and s in EVAL_EARLY:
            started = submit_evaluation(run, EVAL_EARLY[s])
            if started:
                log(f"evaluate: {', '.join(started)} started beside the next stages")
        ran.append(s)
        run.report["stages_run"] = ran
        run.save()
    join_pending(run)
    return run.report
