"""Speed-up of `pdfs train all --seeds` from 1 to 2 Ray workers, both measured in this run.

    .venv/bin/python bench/multiseed_speed.py [--json] [--seeds 2] [--pretrain-steps N]

On one dataset and surrogate (the quick preset's, recorded first, not timed), the wall time of
stage 1 + the refinement of `--seeds` seeds (`train_seeds` without export and evaluation):
  serial_s     one after another in this process (no Ray)
  ray1_s       a local Ray with 1 worker (Ray's start-up and transfers, no parallelism)
  ray2_s       a local Ray with 2 workers
and speedup = ray1_s / ray2_s (the gain from the second worker, Ray's costs on both sides),
ray_overhead = ray1_s / serial_s; then the dataset's recording (the quick preset's 3 groups of
episodes) with 1 and 2 Ray workers, dataset_speedup; and the refinement of seed 0 with
`refine.plant_shards = 2` on 1 and 2 Ray workers (actors), refine_shards_speedup. A control
says whether the machine had a second core to give: two pure-Python busy loops as tasks on 1
and 2 workers (control_speedup, about 2 on two idle cores). Each Ray start (ray.init) is timed
apart and left out of the seeds' wall times. The checkpoints of every variant are checked
equal. The machine is shared: the JSON has the CPU, the load average before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for _sub in ("core", "plant", "training", "host"):
    sys.path.insert(0, str(ROOT / _sub))

from pdfs_core.cpu_features import cpu_model  # noqa: E402


def busy_loop(n: int) -> float:
    """The control: CPU only, no memory traffic, no I/O."""
    t0 = time.process_time()
    x = 0
    for i in range(n):
        x += i * i
    return time.process_time() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--pretrain-steps", type=int, default=200_000,
                    help="stage-1 steps per seed (quick preset: 600000; less keeps the run short)")
    a = ap.parse_args(argv)

    from pdfs_train.config import quick_config
    from pdfs_train.dataset import record
    from pdfs_train.multiseed import train_seeds
    from pdfs_train.pipeline import run_stage
    from pdfs_train.workers import RayPool, SerialPool

    cfg = quick_config()
    cfg.surrogate = dataclasses.replace(cfg.surrogate, global_baselines=False)
    cfg.ppo = dataclasses.replace(cfg.ppo, total_steps=a.pretrain_steps)
    seeds = list(range(a.seeds))
    quiet = lambda line: None  # noqa: E731
    load0 = os.getloadavg()
    base = Path(tempfile.mkdtemp(prefix="pdfs-bench-multiseed-"))
    try:
        shared = base / "shared"
        for s in ("dataset", "surrogate"):
            run_stage(s, cfg, shared, log=quiet)

        def seeds_wall(pool, name):
            out = base / name
            shutil.copytree(shared, out)
            t0 = time.perf_counter()
            rep = train_seeds(cfg, out, seeds, pool, log=quiet, resume=True, stages_after=())
            return time.perf_counter() - t0, {k: v["policy_sha256"] for k, v in rep["seeds"].items()}

        doc = {"cpu": cpu_model(), "cpus": os.cpu_count(), "seeds": len(seeds), "pretrain_steps": a.pretrain_steps,
               "refine": dataclasses.asdict(cfg.refine), "loadavg_before": [round(v, 2) for v in load0]}
        doc["serial_s"], sha_serial = seeds_wall(SerialPool(), "serial")
        sharded = dataclasses.replace(cfg, refine=dataclasses.replace(cfg.refine, plant_shards=2))
        pre = base / "pretrained"
        shutil.copytree(shared, pre)
        shutil.copyfile(base / "serial" / "seeds" / "seed_0" / "policy_pretrain.pt", pre / "policy_pretrain.pt")

        def refine_wall(pool, name):
            d = base / name
            shutil.copytree(pre, d)
            t0 = time.perf_counter()
            run_stage("refine", sharded, d, log=quiet, pool=pool)
            return time.perf_counter() - t0, json.loads((d / "report.json").read_text())["artifacts"]["policy_refine.pt"]["sha256"]

        sha_refine = {}
        shas = {}
        for w in (1, 2):
            t0 = time.perf_counter()
            pool = RayPool(w)
            doc[f"ray{w}_init_s"] = round(time.perf_counter() - t0, 2)
            try:
                doc[f"ray{w}_s"], shas[w] = seeds_wall(pool, f"ray{w}")
                t0 = time.perf_counter()
                record(cfg, log=quiet, pool=pool)
                doc[f"dataset_ray{w}_s"] = time.perf_counter() - t0
                doc[f"refine_shards_ray{w}_s"], sha_refine[w] = refine_wall(pool, f"refine{w}")
                t0 = time.perf_counter()
                list(pool.imap_unordered(busy_loop, [(k, (15_000_000,)) for k in range(2)]))
                doc[f"control_ray{w}_s"] = time.perf_counter() - t0
            finally:
                pool.close()
        doc["same_checkpoints"] = sha_serial == shas[1] == shas[2] and sha_refine[1] == sha_refine[2]
        for k in ("serial_s", "ray1_s", "ray2_s", "dataset_ray1_s", "dataset_ray2_s", "refine_shards_ray1_s",
                  "refine_shards_ray2_s", "control_ray1_s", "control_ray2_s"):
            doc[k] = round(doc[k], 2)
        doc["speedup"] = round(doc["ray1_s"] / doc["ray2_s"], 3)
        doc["ray_overhead"] = round(doc["ray1_s"] / doc["serial_s"], 3)
        doc["dataset_speedup"] = round(doc["dataset_ray1_s"] / doc["dataset_ray2_s"], 3)
        doc["refine_shards_speedup"] = round(doc["refine_shards_ray1_s"] / doc["refine_shards_ray2_s"], 3)
        doc["control_speedup"] = round(doc["control_ray1_s"] / doc["control_ray2_s"], 3)
        doc["loadavg_after"] = [round(v, 2) for v in os.getloadavg()]
    finally:
        shutil.rmtree(base, ignore_errors=True)
    if a.json:
        print(json.dumps(doc, indent=1))
    else:
        print(f"command: .venv/bin/python bench/multiseed_speed.py --seeds {a.seeds} --pretrain-steps {a.pretrain_steps}")
        print(f"CPU {doc['cpu']} ({doc['cpus']} CPUs), load average before/after {doc['loadavg_before']} / {doc['loadavg_after']}")
        print(f"{len(seeds)} seeds, stage 1 {a.pretrain_steps} steps + refinement {cfg.refine.rounds} x {cfg.refine.plant_steps} plant steps each")
        print(f"  one after another (no Ray)   {doc['serial_s']:8.1f} s")
        print(f"  Ray, 1 worker                {doc['ray1_s']:8.1f} s   (ray.init {doc['ray1_init_s']} s, not counted)")
        print(f"  Ray, 2 workers               {doc['ray2_s']:8.1f} s   (ray.init {doc['ray2_init_s']} s, not counted)")
        print(f"  speed-up 1 -> 2 workers      {doc['speedup']:8.3f} x   (Ray 1 worker / no Ray: {doc['ray_overhead']})")
        print(f"  dataset (quick) 1 / 2 workers {doc['dataset_ray1_s']:.1f} s / {doc['dataset_ray2_s']:.1f} s = {doc['dataset_speedup']} x")
        print(f"  refine, 2 plant shards, 1 / 2 workers {doc['refine_shards_ray1_s']:.1f} s / "
              f"{doc['refine_shards_ray2_s']:.1f} s = {doc['refine_shards_speedup']} x")
        print(f"  control: 2 busy loops, 1 / 2 workers {doc['control_ray1_s']:.2f} s / {doc['control_ray2_s']:.2f} s "
              f"= {doc['control_speedup']} x (about 2 where a second core is free)")
        print(f"  same checkpoints (seeds: no Ray, 1, 2 workers; shards: 1, 2 workers): {doc['same_checkpoints']}")
    return 0 if doc["same_checkpoints"] else 1


if __name__ == "__main__":
    sys.exit(main())
