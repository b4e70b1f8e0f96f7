"""Reference-plant throughput: simulated seconds per wall second, one fish and batches.

    .venv/bin/python bench/plant_speed.py [--json] [--seconds S] [--batch 16,64]

Measures (best of `--repeats` runs, each `--seconds` of plant time per fish, a 3 Hz 20 deg
gait from precomputed setpoints so that only the plant is timed):
- one_fish_chunk{2,5}: FishPlant.step(setpoints, nsteps=2 or 5), the emulator's lockstep
  pattern (target >= 50x real time at 2-5 ms chunks);
- one_fish_step1: nsteps=1 calls (the worst case);
- batch_N: PlantBatch(N).step(setpoints, 5), aggregate fish-seconds per wall second (target
  >= 200x) and the ratio to one_fish_chunk5 measured in the same process;
- raw_mj_step: bare mujoco.mj_step on the same model (the floor: what the engine alone costs).
The machine may be shared: the JSON records the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "training"))

import mujoco  # noqa: E402

from pdfs_train.plant import FishPlant, PlantBatch, PlantParams, load_model  # noqa: E402


def setpoints(nsteps: int, chunk: int, n: int | None = None) -> np.ndarray:
    t = np.arange(0, nsteps, chunk) * 1e-3
    ph = np.array([0.0, -np.pi / 3, -2 * np.pi / 3])
    sp = np.radians(20) * np.sin(2 * np.pi * 3.0 * t[:, None] + ph)
    return sp if n is None else np.repeat(sp[:, None, :], n, axis=1)


def time_one(seconds: float, chunk: int) -> float:
    p = FishPlant(seed=0)
    nsteps = int(round(seconds / p.params.dt))
    sps = setpoints(nsteps, chunk)
    t0 = time.perf_counter()
    for sp in sps:
        p.step(sp, chunk)
    return p.t / (time.perf_counter() - t0)


def time_batch(seconds: float, n: int, chunk: int = 5) -> float:
    b = PlantBatch(n, seed=0)
    nsteps = int(round(seconds / b.params.dt))
    sps = setpoints(nsteps, chunk, n)
    t0 = time.perf_counter()
    for sp in sps:
        b.step(sp, chunk)
    return float(b.t.sum()) / (time.perf_counter() - t0)


def time_raw(seconds: float) -> float:
    m = load_model(PlantParams())
    d = mujoco.MjData(m)
    nsteps = int(round(seconds / m.opt.timestep))
    d.ctrl[:] = (0.1, 0.2, 0.3)
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nsteps)
    return d.time / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="reference-plant throughput (sim s per wall s)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seconds", type=float, default=10.0, help="plant seconds per fish per run (default 10)")
    ap.add_argument("--batch", default="16,64", help="batch sizes (default 16,64)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per case, best kept (default 3)")
    args = ap.parse_args(argv)
    batches = [int(x) for x in args.batch.split(",") if x.strip()]
    load0 = os.getloadavg()

    def best(fn, *a):
        return max(fn(*a) for _ in range(args.repeats))

    res: dict = {"command": "bench/plant_speed.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                 "cpus": os.cpu_count(), "seconds_per_run": args.seconds}
    res["raw_mj_step"] = best(time_raw, args.seconds)
    res["one_fish_chunk5"] = best(time_one, args.seconds, 5)
    res["one_fish_chunk2"] = best(time_one, args.seconds, 2)
    res["one_fish_step1"] = best(time_one, args.seconds / 2, 1)
    for n in batches:
        sec = max(1.0, args.seconds * 16 / n)
        v = best(time_batch, sec, n)
        res[f"batch_{n}"] = v
        res[f"batch_{n}_vs_one_fish"] = v / res["one_fish_chunk5"]
    res["load_before"] = [round(x, 2) for x in load0]
    res["load_after"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(f"# {res['command']}  ({res['cpus']} CPUs, load {res['load_before'][0]} -> {res['load_after'][0]})")
        print("sim seconds per wall second:")
        for k, v in res.items():
            if k.startswith(("raw", "one_fish", "batch")) and not k.endswith("vs_one_fish"):
                extra = f"   ({res[k + '_vs_one_fish']:.1f}x one fish)" if k + "_vs_one_fish" in res else ""
                print(f"  {k:18s} {v:8.1f}{extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
