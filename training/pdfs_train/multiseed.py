"""Many seeds, one choice: `pdfs train all --seeds N|A-B [--workers W] [--ray ADDRESS]`.

One dataset and one surrogate fit (the config's own seed, in OUT), then stage 1 and the
refinement of every seed as independent tasks (`train_seed`, on a `pdfs_train.workers`
pool), each in OUT/seeds/seed_N/ (its checkpoints, report.json and tb/). A task gets the
config and the surrogate's bytes and returns its files and report, so a worker on another
machine needs no shared disk.

The chosen seed (`select.rule`, docs/training.md): by default the one whose refined policy
does best on held-out validation trials on the plant (`validate_seed`, pdfs_train.validation:
the deployed float policy, tasks of a stream of their own that neither the training nor the
evaluation draws from), ties by the lower median e_pos, then the lower seed; `rule = "plant"`
is the earlier rule, the refinement's last-round plant success, then its plant return, then
the lower seed. The validation of every seed runs as tasks on the same pool and is kept in
OUT/seeds/seed_N/validation.json with the settings and the policy it measured. The chosen
seed's checkpoints are copied into OUT, exported and evaluated there (the evaluation's tasks
come from the config's seed, the same whichever seed is chosen). OUT/report.json gets `seeds`
(one summary per seed) and `chosen`.

A seed is finished when OUT/seeds/seed_N/report.json holds its refinement; `resume=True` keeps
the finished seeds (and the dataset and surrogate, when their config is this one: the `select`
section aside, which no stage reads) and runs the rest; a kept validation is reused when its
settings and policy are this run's, so changing `select` and resuming re-chooses without
training again. Ctrl-C cancels the running tasks; what finished stays.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import sys
import tempfile
import time
from pathlib import Path

from pdfs_train.config import TrainConfig
from pdfs_train.pipeline import PipelineError, Run, _jsonable, _sha256, pdfs_time_to_criterion, run_stage

SEED_FILES = ("policy_pretrain.pt", "policy_refine.pt")
CHOICE_RULES = {
    "validation": "validation success of the refined policy on held-out plant trials, then its lower median "
                  "e_pos, then the lower seed",
    "plant": "refinement's plant success in the last round, then its plant return, then the lower seed",
}
VALIDATION_FILE = "validation.json"
FAULT_ENV = "PDFS_FAULT_KILL_SEED"
"""fault injection for the tests: "SEED:MARKER" kills the worker process (SIGKILL) of that
seed's task between stage 1 and the refinement, once (MARKER, a file, records it)"""


def parse_seeds(spec: str) -> list[int]:
    """`N` (seeds 0 .. N-1) or `A-B` (A to B, both included)."""
    s = str(spec).strip()
    try:
        if "-" in s:
            a, b = (int(x) for x in s.split("-", 1))
            if a < 0 or b < a:
                raise ValueError
            return list(range(a, b + 1))
        n = int(s)
        if n < 1:
            raise ValueError
        return list(range(n))
    except ValueError:
        raise PipelineError(f"--seeds {spec!r} is neither a count N >= 1 nor a range A-B with 0 <= A <= B",
                            hint="e.g. --seeds 4 (seeds 0-3) or --seeds 4-7") from None


def _config_for_seed(cfg_dict: dict, seed: int) -> TrainConfig:
    cfg = TrainConfig.from_dict(cfg_dict)
    cfg.seed = int(seed)
    return cfg


def _maybe_fault(seed: int) -> None:
    spec = os.environ.get(FAULT_ENV, "")
    if not spec:
        return
    s, _, marker = spec.partition(":")
    if int(s) == seed and marker and not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)


def train_seed(cfg_dict: dict, seed: int, surrogate: bytes) -> dict:
    """Stage 1 and the refinement of one seed, from the shared surrogate's bytes: returns the
    seed's files (checkpoints, event files) and its report. A pure function of its arguments."""
    cfg = _config_for_seed(cfg_dict, seed)
    with tempfile.TemporaryDirectory(prefix=f"pdfs-seed{seed}-") as d:
        d = Path(d)
        (d / "surrogate.pt").write_bytes(surrogate)

        def log(line):
            print(f"seed {seed}: {line}", file=sys.stderr, flush=True)   # Ray relays it to the driver's stderr

        run_stage("pretrain", cfg, d, log=log)
        _maybe_fault(seed)
        report = run_stage("refine", cfg, d, log=log)
        files = {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
                 if p.is_file() and p.name not in ("surrogate.pt", "report.json")}
    return {"seed": seed, "report": report, "files": files, "host": socket.gethostname(), "pid": os.getpid(),
            "node": _ray_node_id()}


def validate_seed(cfg_dict: dict, seed: int, policy: bytes) -> dict:
    """The validation (pdfs_train.validation) of one seed's refined policy (its checkpoint's
    bytes), with the run's config (its own seed: the same tasks for every seed). A pure
    function of its arguments."""
    import torch

    from pdfs_train import validation
    from pdfs_train.evaluate import CheckpointController

    cfg = TrainConfig.from_dict(cfg_dict)
    torch.set_num_threads(cfg.torch_threads)
    with tempfile.TemporaryDirectory(prefix=f"pdfs-val{seed}-") as d:
        path = Path(d) / "policy_refine.pt"
        path.write_bytes(policy)
        res = validation.validate(CheckpointController(path), cfg)
    return {"seed": seed, "validation": res, "host": socket.gethostname(), "pid": os.getpid()}


def _ray_node_id() -> str | None:
    """The Ray node this runs on (a cluster may have several per host), None outside Ray."""
    ray = sys.modules.get("ray")
    if ray is None or not ray.is_initialized():
        return None
    return ray.get_runtime_context().get_node_id()


def seed_summary(rep: dict, val: dict | None = None) -> dict:
    """The figures the choice and the per-seed table use, from a seed's report and its
    validation (None: not validated)."""
    st = rep["stages"]
    pre, ref = st.get("pretrain", {}), st.get("refine", {})
    last = (ref.get("rounds") or [{}])[-1]
    return {"pretrain_return": pre.get("return_final"), "pretrain_success": pre.get("success_final"),
            "plant_success": last.get("plant_success"), "plant_return": last.get("plant_return"),
            "plant_e_pos": last.get("plant_e_pos"), "drop": (ref.get("transfer") or {}).get("drop"),
            "pretrain_s": pre.get("wall_s"), "refine_s": ref.get("wall_s"),
            "policy_sha256": rep["artifacts"].get("policy_refine.pt", {}).get("sha256"),
            "validation_success": (val or {}).get("success"), "validation_e_pos_median": (val or {}).get("e_pos_median"),
            "validation_by_flow": (val or {}).get("by_flow"), "validation_by_class": (val or {}).get("by_class")}


def choose(summaries: dict[int, dict], rule: str = "validation") -> int:
    """The seed `rule` keeps (CHOICE_RULES); a figure that is missing ranks last."""
    def key(item):
        seed, s = item
        if rule == "validation":
            succ = s.get("validation_success")
            e = s.get("validation_e_pos_median")
            return (succ if succ is not None else -1.0, -e if e is not None else float("-inf"), -seed)
        succ = s["plant_success"] if s["plant_success"] is not None else -1.0
        ret = s["plant_return"] if s["plant_return"] is not None else float("-inf")
        return (succ, ret, -seed)

    if rule not in CHOICE_RULES:
        raise ValueError(f"unknown choice rule {rule!r}; known: {', '.join(CHOICE_RULES)}")
    return max(summaries.items(), key=key)[0]


def _training_part(cfg_dict: dict) -> dict:
    """The config without `select` (the choice; no stage reads it)."""
    return {k: v for k, v in cfg_dict.items() if k != "select"}


def _seed_dir(out: Path, seed: int) -> Path:
    return out / "seeds" / f"seed_{seed}"


def _finished(out: Path, seed: int, cfg_dict: dict) -> dict | None:
    p = _seed_dir(out, seed) / "report.json"
    if not p.exists():
        return None
    rep = json.loads(p.read_text())
    want = _training_part(dict(cfg_dict, seed=seed))
    if "refine" not in rep.get("stages", {}) or _training_part(rep.get("config") or {}) != want:
        return None
    if not all((_seed_dir(out, seed) / f).exists() for f in SEED_FILES):
        return None
    return rep


def _keep(out: Path, res: dict, surrogate_sha: str) -> dict:
    d = _seed_dir(out, res["seed"])
    if d.exists():
        shutil.rmtree(d)
    for name, data in res["files"].items():
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    rep = res["report"]
    rep["worker"] = {"host": res["host"], "pid": res["pid"], "node": res.get("node")}
    rep["surrogate_sha256"] = surrogate_sha
    tmp = d / ".report.json.tmp"
    tmp.write_text(json.dumps(_jsonable(rep), indent=1, allow_nan=False))
    os.replace(tmp, d / "report.json")
    return rep


def _shared_done(out: Path, cfg_dict: dict) -> bool:
    p = out / "report.json"
    if not p.exists() or not (out / "surrogate.pt").exists() or not (out / "dataset.npz").exists():
        return False
    rep = json.loads(p.read_text())
    arts = rep.get("artifacts", {})
    return (_training_part(rep.get("config") or {}) == _training_part(cfg_dict)
            and {"dataset", "surrogate"} <= set(rep.get("stages", {}))
            and arts.get("surrogate.pt", {}).get("sha256") == _sha256(out / "surrogate.pt"))


def _validation_settings(cfg_dict: dict, policy_sha: str) -> dict:
    """What a validation depends on: a kept one is reused only when all of it is the same."""
    return {"seed": cfg_dict["seed"], "select": cfg_dict["select"], "task": cfg_dict["task"],
            "eval_tasks": cfg_dict["eval"]["tasks"], "eval_flows": cfg_dict["eval"]["flows"],
            "policy_sha256": policy_sha}


def _validations(out: Path, cfg_dict: dict, seeds: list[int], pool, log) -> dict[int, dict]:
    """Every seed's validation: kept ones reused, the others run as tasks on the pool and
    written to OUT/seeds/seed_N/validation.json as each arrives."""
    got, todo = {}, []
    for seed in seeds:
        d = _seed_dir(out, seed)
        want = _validation_settings(cfg_dict, _sha256(d / "policy_refine.pt"))
        p = d / VALIDATION_FILE
        kept = json.loads(p.read_text()) if p.exists() else None
        if kept is not None and kept.get("settings") == want:
            got[seed] = kept["validation"]
        else:
            todo.append((seed, want))
    if got:
        log(f"== validation of seed(s) {', '.join(map(str, sorted(got)))}: kept")
    if todo:
        log(f"== validation of seed(s) {', '.join(str(sd) for sd, _ in todo)} on {pool.workers} {pool.kind} worker(s)")
    settings = dict(todo)
    it = pool.imap_unordered(validate_seed, [(seed, (cfg_dict, seed, (_seed_dir(out, seed) / "policy_refine.pt").read_bytes()))
                                             for seed, _ in todo])
    try:
        for seed, res in it:
            doc = {"settings": settings[seed], "validation": res["validation"], "host": res["host"]}
            tmp = _seed_dir(out, seed) / f".{VALIDATION_FILE}.tmp"
            tmp.write_text(json.dumps(_jsonable(doc), indent=1, allow_nan=False))
            os.replace(tmp, _seed_dir(out, seed) / VALIDATION_FILE)
            got[seed] = res["validation"]
            v = res["validation"]
            log(f"seed {seed} validated: success {v['success']:.3f} ({v['n']} trials), "
                f"median e_pos {v['e_pos_median']:.3f} m, {v['wall_s']:.0f} s")
    finally:
        it.close()
    return got


def train_seeds(cfg: TrainConfig, out, seeds: list[int], pool, log=print, resume: bool = False,
                stages_after=("export", "evaluate"), on_seed=None) -> dict:
    """The whole multi-seed run in `out`; returns its report. `on_seed(seed, summary)` is
    called as each seed is kept (the CLI prints progress; the tests interrupt there)."""
    out = Path(out)
    cfg.validate()
    cfg_dict = cfg.to_dict()
    t0 = time.perf_counter()
    if resume and _shared_done(out, cfg_dict):
        log(f"== dataset and surrogate: kept from {out} (--resume)")
    else:
        for s in ("dataset", "surrogate"):
            run_stage(s, cfg, out, log=log, pool=pool)
    surrogate = (out / "surrogate.pt").read_bytes()
    sur_sha = _sha256(out / "surrogate.pt")
    reports: dict[int, dict] = {}
    todo = []
    for seed in seeds:
        rep = _finished(out, seed, cfg_dict) if resume else None
        if rep is not None and rep.get("surrogate_sha256") == sur_sha:
            reports[seed] = rep
        else:
            todo.append(seed)
    if reports:
        log(f"== seeds {', '.join(map(str, sorted(reports)))}: finished before, kept (--resume)")
    log(f"== stage 1 + refinement of seed(s) {', '.join(map(str, todo)) or '-'} on {pool.workers} {pool.kind} worker(s)")
    it = pool.imap_unordered(train_seed, [(seed, (cfg_dict, seed, surrogate)) for seed in todo])
    try:
        for seed, res in it:
            reports[seed] = _keep(out, res, sur_sha)
            summ = seed_summary(reports[seed])
            log(f"seed {seed} finished ({len(reports)}/{len(seeds)}): plant success {summ['plant_success']}, "
                f"plant return {summ['plant_return']}")
            if on_seed is not None:
                on_seed(seed, summ)
    finally:
        it.close()
    rule = cfg.select.rule
    vals = _validations(out, cfg_dict, sorted(reports), pool, log) if rule == "validation" else {}
    summaries = {seed: seed_summary(reports[seed], vals.get(seed)) for seed in sorted(reports)}
    chosen = choose(summaries, rule)
    log(f"== chosen seed {chosen} ({CHOICE_RULES[rule]})")
    for name in SEED_FILES:
        shutil.copyfile(_seed_dir(out, chosen) / name, out / name)
    run = Run(cfg, out, log)
    for name in SEED_FILES:
        run.artifact(name)
    for s in ("pretrain", "refine"):
        run.report["stages"][s] = reports[chosen]["stages"][s]
    run.report["pdfs_time_to_criterion"] = pdfs_time_to_criterion(run.report, cfg.compare.criterion_success)
    run.report["seeds"] = {str(seed): dict(summ, dir=str(_seed_dir(out, seed).relative_to(out)),
                                           host=reports[seed].get("worker", {}).get("host"))
                           for seed, summ in summaries.items()}
    run.report["chosen"] = {"seed": chosen, "rule": CHOICE_RULES[rule], **summaries[chosen]}
    run.report["workers"] = pool.describe()
    run.report["seeds_wall_s"] = round(time.perf_counter() - t0, 2)
    run.save()
    for s in stages_after:
        run_stage(s, cfg, out, log=log)
    run = Run(cfg, out, log)
    run.report["stages_run"] = ["dataset", "surrogate", "seeds", *stages_after]
    run.save()
    return run.report


def finished_seeds(out, cfg: TrainConfig, seeds: list[int]) -> list[int]:
    """The seeds of `seeds` whose results are kept in OUT/seeds (what --resume keeps)."""
    cfg_dict = cfg.to_dict()
    return [s for s in seeds if _finished(Path(out), s, cfg_dict) is not None]
