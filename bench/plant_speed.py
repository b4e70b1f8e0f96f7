"""Reference-plant throughput: simulated seconds per wall second, one fish and batches, the C
engine against the Python one (today's model) in the same run.

    .venv/bin/python bench/plant_speed.py [--json] [--seconds S] [--batch 16,64] [--repeats R]

Every case runs `--repeats` times, the cases interleaved (so a change of load hits them
alike), and reports the median; ratios are medians of the per-repeat ratios. A 3 Hz 20 deg
travelling wave from precomputed setpoints, so that only the plant is timed. Keys:
- python_one_fish_x_realtime: FishPlant(backend="python").step(sp, 5), today's model;
- one_fish_x_realtime: the same with the C engine (default), and one_fish_vs_python;
  one_fish_chunk2, one_fish_step1: nsteps=2 and 1 calls (the emulator's 2-5 ms chunks, the
  worst case);
- batch{N}_x_realtime: PlantBatch(N).step(sp, 5) with the C engine, aggregate fish-seconds
  per wall second on all cores (threads in C); python_batch64_x_realtime: the Python engine
  (mujoco.rollout on a thread pool);
- *_euler_*: the same with PlantParams(integrator="euler"), the cheaper MuJoCo step offered
  beside the calibrated implicitfast (docs/plant.md, "Throughput");
- raw_mj_step, raw_mj_step_euler: bare mujoco.mj_step on the same model, one core (the floor).
The machine may be shared: the JSON records the CPU, the load average before and after.
"""

from __future__ import annotations

import argparse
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

import mujoco  # noqa: E402

from pdfs_core.cpu_features import cpu_model  # noqa: E402
from pdfs_plant import FishPlant, PlantBatch, PlantParams, load_model  # noqa: E402

EULER = PlantParams(integrator="euler")


def setpoints(nsteps: int, chunk: int, n: int | None = None) -> np.ndarray:
    t = np.arange(0, nsteps, chunk) * 1e-3
    ph = np.array([0.0, -np.pi / 3, -2 * np.pi / 3])
    sp = np.radians(20) * np.sin(2 * np.pi * 3.0 * t[:, None] + ph)
    return sp if n is None else np.repeat(sp[:, None, :], n, axis=1)


def time_one(seconds: float, chunk: int, backend: str, params: PlantParams | None = None) -> float:
    p = FishPlant(params, seed=0, backend=backend)
    nsteps = int(round(seconds / p.params.dt))
    sps = [tuple(float(v) for v in row) for row in setpoints(nsteps, chunk)]
    t0 = time.perf_counter()
    for sp in sps:
        p.step(sp, chunk)
    return p.t / (time.perf_counter() - t0)


def time_batch(seconds: float, n: int, backend: str, params: PlantParams | None = None, chunk: int = 5) -> float:
    b = PlantBatch(n, params, seed=0, backend=backend)
    nsteps = int(round(seconds / b.params.dt))
    sps = setpoints(nsteps, chunk, n)
    t0 = time.perf_counter()
    for sp in sps:
        b.step(sp, chunk)
    v = float(b.t.sum()) / (time.perf_counter() - t0)
    b.close()
    return v


def time_raw(seconds: float, params: PlantParams | None = None) -> float:
    m = load_model(params or PlantParams())
    d = mujoco.MjData(m)
    nsteps = int(round(seconds / m.opt.timestep))
    d.ctrl[:] = (0.1, 0.2, 0.3)
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nsteps)
    return d.time / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="reference-plant throughput (sim s per wall s), C vs Python engine")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seconds", type=float, default=5.0, help="plant seconds per fish per run (default 5)")
    ap.add_argument("--batch", default="16,64", help="batch sizes for the C engine (default 16,64)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per case, median kept (default 3)")
    args = ap.parse_args(argv)
    batches = [int(x) for x in args.batch.split(",") if x.strip()]
    if 64 not in batches:
        batches.append(64)
    s = args.seconds
    bsec = {n: max(1.0, s * 16 / n) for n in batches}
    cases = {
        "raw_mj_step": lambda: time_raw(s),
        "raw_mj_step_euler": lambda: time_raw(s, EULER),
        "python_one_fish_x_realtime": lambda: time_one(s, 5, "python"),
        "one_fish_x_realtime": lambda: time_one(s, 5, "c"),
        "one_fish_chunk2": lambda: time_one(s, 2, "c"),
        "one_fish_step1": lambda: time_one(s / 2, 1, "c"),
        "one_fish_euler_x_realtime": lambda: time_one(s, 5, "c", EULER),
        "python_batch64_x_realtime": lambda: time_batch(bsec[64], 64, "python"),
        **{f"batch{n}_x_realtime": (lambda n=n: time_batch(bsec[n], n, "c")) for n in batches},
        "batch64_euler_x_realtime": lambda: time_batch(bsec[64], 64, "c", EULER),
    }
    load0 = os.getloadavg()
    runs: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeats):
        for k, fn in cases.items():
            runs[k].append(fn())
    med = {k: statistics.median(v) for k, v in runs.items()}

    def ratio(a: str, b: str) -> float:
        return statistics.median(x / y for x, y in zip(runs[a], runs[b]))

    res: dict = {"command": "bench/plant_speed.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                 "cpu": cpu_model(), "cpus": os.cpu_count(), "seconds_per_run": s, "repeats": args.repeats,
                 "statistic": "median", **{k: round(v, 1) for k, v in med.items()}}
    res["one_fish_vs_python"] = round(ratio("one_fish_x_realtime", "python_one_fish_x_realtime"), 2)
    res["one_fish_euler_vs_python"] = round(ratio("one_fish_euler_x_realtime", "python_one_fish_x_realtime"), 2)
    res["batch64_vs_python_batch64"] = round(ratio("batch64_x_realtime", "python_batch64_x_realtime"), 2)
    res["batch64_vs_one_fish"] = round(ratio("batch64_x_realtime", "one_fish_x_realtime"), 2)
    res["load_before"] = [round(x, 2) for x in load0]
    res["load_after"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(f"# {res['command']}  ({res['cpu']}, {res['cpus']} CPUs, load {res['load_before'][0]} -> "
              f"{res['load_after'][0]}; median of {args.repeats})")
        print("sim seconds per wall second:")
        for k in cases:
            print(f"  {k:28s} {res[k]:8.1f}")
        for k in ("one_fish_vs_python", "one_fish_euler_vs_python", "batch64_vs_python_batch64", "batch64_vs_one_fish"):
            print(f"  {k:28s} {res[k]:8.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
