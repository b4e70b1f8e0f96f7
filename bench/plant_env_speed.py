"""The training plant environment's speed (PlantVecEnv: the plant, the CPG, the sensors, the
tracker and the board's obs bookkeeping, one CPG cycle per fish per step), in variants measured
in the same run, repeats interleaved, medians:

- `numpy_cpg_implicitfast`: the CPG stepped in NumPy one millisecond per call (the cycle runner
  before Cpg.advance) on the implicitfast plant: the baseline;
- `c_cpg_implicitfast`: Cpg.advance in C (csrc/cpg_step.c), the same plant;
- `c_cpg_euler`: the same on the euler plant (the `full` preset's since issue 15).

    .venv/bin/python bench/plant_env_speed.py [--json] [--fish 16] [--steps 6] [--repeats 5]

Prints cycle-steps per second (fish x steps / s) per variant and each variant's ratio to the
baseline; the JSON records the CPU model and the load average before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for _sub in ("core", "plant", "training", "host"):
    sys.path.insert(0, str(ROOT / _sub))

VARIANTS = (("numpy_cpg_implicitfast", "numpy", "implicitfast"), ("c_cpg_implicitfast", "c", "implicitfast"),
            ("c_cpg_euler", "c", "euler"))


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def make_env(n_fish: int, cpg: str, integrator: str):
    from pdfs_train.config import TaskConfig
    from pdfs_train.envs.plant_env import PlantVecEnv

    env = PlantVecEnv(n_fish, dataclasses.replace(TaskConfig(), integrator=integrator), seed=0)
    env.reset(seed=0)                     # (a seeded reset builds the env's CycleSim again)
    if cpg == "numpy":
        env.sim.cpg._clib = None          # Cpg.advance's NumPy path: one step() per millisecond
    elif env.sim.cpg._c_lib() is None:
        raise SystemExit("the C CPG kernel does not build here: nothing to compare")
    return env


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fish", type=int, default=16)
    ap.add_argument("--steps", type=int, default=6, help="env steps (cycles per fish) per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    envs = {name: make_env(args.fish, cpg, integ) for name, cpg, integ in VARIANTS}
    rngs = {name: np.random.default_rng(1) for name in envs}
    rates: dict[str, list[float]] = {name: [] for name in envs}
    for name, env in envs.items():                 # one warm-up step each
        env.step(rngs[name].uniform(-1, 1, (args.fish, 3)))
    for _ in range(args.repeats):
        for name, env in envs.items():
            t = time.perf_counter()
            for _ in range(args.steps):
                env.step(rngs[name].uniform(-1, 1, (args.fish, 3)))
            rates[name].append(args.fish * args.steps / (time.perf_counter() - t))
    base = statistics.median(rates[VARIANTS[0][0]])
    out = {
        "cycle_steps_per_s": {k: round(statistics.median(v), 1) for k, v in rates.items()},
        "vs_numpy_cpg_implicitfast": {k: round(statistics.median(v) / base, 2) for k, v in rates.items()},
        "runs": {k: [round(x, 1) for x in v] for k, v in rates.items()},
        "settings": {"fish": args.fish, "steps": args.steps, "repeats": args.repeats},
        "cpu": cpu_model(), "cpus": os.cpu_count(),
        "loadavg_before": [round(x, 2) for x in load0], "loadavg_after": [round(x, 2) for x in os.getloadavg()],
    }
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k in rates:
            print(f"{k}: {out['cycle_steps_per_s'][k]} cycle-steps/s ({out['vs_numpy_cpg_implicitfast'][k]}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
