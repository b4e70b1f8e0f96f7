"""Many seeds, one choice: `pdfs train all --seeds N|A-B [--workers W] [--ray ADDRESS]`.

One dataset and one surrogate fit (the config's own seed, in OUT), then stage 1 and the
refinement of every seed as independent tasks (`train_seed`, on a `pdfs_train.workers`
pool), each in OUT/seeds/seed_N/ (its checkpoints, report.json and tb/). A task gets the
config and the surrogate's bytes and returns its files and report, so a worker on another
machine needs no shared disk.

The chosen seed is the one whose refinement did best on the plant, in its last round: the
highest plant success, ties broken by the plant return, then by the lower seed. The
evaluation never takes part. Its checkpoints are copied into OUT, exported and evaluated
there (the evaluation's tasks come from the config's seed, the same whichever seed is
chosen). OUT/report.json gets `seeds` (one summary per seed) and `chosen`.

A seed is finished when OUT/seeds/seed_N/report.json holds its refinement; `resume=True` keeps
the finished seeds (and the dataset and surrogate, when their config is this one) and runs
the rest. Ctrl-C cancels the running tasks; what finished stays.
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
CHOICE_RULE = "refinement's plant success in the last round, then its plant return, then the lower seed"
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


def _ray_node_id() -> str | None:
    """The Ray node this runs on (a cluster may have several per host), None outside Ray."""
    ray = sys.modules.get("ray")
    if ray is None or not ray.is_initialized():
        return None
    return ray.get_runtime_context().get_node_id()


def seed_summary(rep: dict) -> dict:
    """The figures the choice and the per-seed table use, from a seed's report."""
    st = rep["stages"]
    pre, ref = st.get("pretrain", {}), st.get("refine", {})
    last = (ref.get("rounds") or [{}])[-1]
    return {"pretrain_return": pre.get("return_final"), "pretrain_success": pre.get("success_final"),
            "plant_success": last.get("plant_success"), "plant_return": last.get("plant_return"),
            "plant_e_pos": last.get("plant_e_pos"), "drop": (ref.get("transfer") or {}).get("drop"),
            "pretrain_s": pre.get("wall_s"), "refine_s": ref.get("wall_s"),
            "policy_sha256": rep["artifacts"].get("policy_refine.pt", {}).get("sha256")}


def choose(summaries: dict[int, dict]) -> int:
    def key(item):
        seed, s = item
        succ = s["plant_success"] if s["plant_success"] is not None else -1.0
        ret = s["plant_return"] if s["plant_return"] is not None else float("-inf")
        return (succ, ret, -seed)

    return max(summaries.items(), key=key)[0]


def _seed_dir(out: Path, seed: int) -> Path:
    return out / "seeds" / f"seed_{seed}"


def _finished(out: Path, seed: int, cfg_dict: dict) -> dict | None:
    p = _seed_dir(out, seed) / "report.json"
    if not p.exists():
        return None
    rep = json.loads(p.read_text())
    want = dict(cfg_dict, seed=seed)
    if "refine" not in rep.get("stages", {}) or rep.get("config") != want:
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
    return (rep.get("config") == cfg_dict and {"dataset", "surrogate"} <= set(rep.get("stages", {}))
            and arts.get("surrogate.pt", {}).get("sha256") == _sha256(out / "surrogate.pt"))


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
    summaries = {seed: seed_summary(reports[seed]) for seed in sorted(reports)}
    chosen = choose(summaries)
    log(f"== chosen seed {chosen} ({CHOICE_RULE})")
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
    run.report["chosen"] = {"seed": chosen, "rule": CHOICE_RULE, **summaries[chosen]}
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
