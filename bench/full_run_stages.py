"""The stages of `pdfs train all` after the dataset, in one process with one pool, as `all`
runs them (the surrogate's global baselines beside the later stages), on a dataset recorded
before (the dataset stage's code and seed give it bitwise: docs/training.md).

    .venv/bin/python bench/full_run_stages.py --dataset RUN/dataset.npz --out DIR [--config full] [--workers 2]

For timing the stages after the dataset when the machine is too loaded to record it again;
DIR/report.json holds every stage's wall_s, and a `dataset_reused` entry naming the file.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for _sub in ("core", "plant", "training", "host"):
    sys.path.insert(0, str(ROOT / _sub))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--config", default="full")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    from pdfs_train import pipeline
    from pdfs_train.config import load_config
    from pdfs_train.seeding import seed_everything
    from pdfs_train.workers import make_pool

    log = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    cfg = load_config(args.config)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(args.dataset, out / "dataset.npz")
    pool = make_pool(args.workers, None, log=log)
    try:
        seed_everything(cfg.seed, threads=cfg.torch_threads)
        run = pipeline.Run(cfg, out, log, pool)
        run.artifact("dataset.npz")
        run.report["dataset_reused"] = {"from": str(Path(args.dataset).resolve()),
                                        "load_before": [round(x, 2) for x in os.getloadavg()]}
        t_all = time.perf_counter()
        for s in pipeline.STAGE_ORDER[1:]:
            log(f"== stage {s} ({cfg.name}, seed {cfg.seed}) -> {out}")
            t0 = time.perf_counter()
            res = pipeline.STAGES[s](run)
            res["wall_s"] = round(time.perf_counter() - t0, 2)
            res["load_after"] = [round(x, 2) for x in os.getloadavg()]
            run.report["stages"][s] = res
            run.report["stages_run"] = run.report.get("stages_run", []) + [s]
            run.save()
        pipeline.join_pending(run)
        run.report["after_dataset_wall_s"] = round(time.perf_counter() - t_all, 2)
        run.save()
    finally:
        pool.close()
    print(out / "report.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
