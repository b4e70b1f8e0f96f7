"""The surrogate fit: the one-network-at-a-time loop against the stacked fit, one run.

    .venv/bin/python bench/surrogate_fit_speed.py --dataset runs/full/dataset.npz [--json]
        [--epochs 3] [--repeats 3] [--accuracy NAME ...] [--reference runs/full/report.json]

Speed (every variant, alternating, `--repeats` times; medians): the networks of the
surrogate stage (`--kinds`: by default the 3 experts and the 2 global baselines) fitted for exactly `--epochs` epochs each
(patience = epochs, so none stops early), as `sequential` (`train.fit_expert` one after another,
the loop before issue 15) and `stacked` (`batched.fit_stacked`, all five in one model), at
mini-batch 64 and larger, on 1 and 2 torch threads. Figures: seconds, training rows per second
(rows x epochs summed over the networks / seconds) and the ratio against `sequential_b64_t1`
measured in the same run.

Accuracy (`--accuracy NAME`, repeatable; names below): the whole fit of that variant with its
own schedule to its early stopping, then R^2 and MAE per mode on the test episodes and Drift(K)
(as `pdfs train surrogate` reports them), its wall time and epochs. `--reference REPORT` adds
the surrogate figures of a report.json (e.g. today's `pdfs train all` on the same dataset).
The JSON records the CPU and the load average before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for _sub in ("core", "plant", "training", "host"):
    sys.path.insert(0, str(ROOT / _sub))

import torch  # noqa: E402

from pdfs_train.config import SurrogateConfig, full_config  # noqa: E402

# name -> (stacked, threads, SurrogateConfig overrides of the full preset's surrogate section)
SPEED_VARIANTS = {
    "sequential_b64_t1": (False, 1, {}),
    "stacked_b64_t1": (True, 1, {}),
    "stacked_b64_t2": (True, 2, {}),
    "stacked_b256_t1": (True, 1, {"batch_size": 256}),
    "stacked_b256_t2": (True, 2, {"batch_size": 256}),
    "stacked_b512_t2": (True, 2, {"batch_size": 512}),
}
ACCURACY_VARIANTS = {
    "preset": (True, 1, {}),
    "today": (False, 1, {"lr_schedule": "constant", "batch_size": 64, "lr": 1e-3, "patience": 30, "max_epochs": 300}),
    "stacked_today": (True, 2, {"lr_schedule": "constant", "batch_size": 64, "lr": 1e-3, "patience": 30,
                                "max_epochs": 300}),
    "b256_cos60": (True, 2, {"batch_size": 256, "lr": 2e-3, "lr_schedule": "cosine", "max_epochs": 60, "patience": 60}),
    "b256_cos40": (True, 2, {"batch_size": 256, "lr": 2e-3, "lr_schedule": "cosine", "max_epochs": 40, "patience": 40}),
    "b512_cos60": (True, 2, {"batch_size": 512, "lr": 3e-3, "lr_schedule": "cosine", "max_epochs": 60, "patience": 60}),
    "b128_cos40": (True, 2, {"batch_size": 128, "lr": 1.5e-3, "lr_schedule": "cosine", "max_epochs": 40,
                             "patience": 40}),
}


def load_avg() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        return next((ln.split(":", 1)[1].strip() for ln in out.splitlines() if ln.startswith("Model name")), "?")
    except (OSError, subprocess.SubprocessError):
        return "?"


def surrogate_cfg(over: dict) -> SurrogateConfig:
    return dataclasses.replace(full_config().surrogate, **over)


KINDS = ["partitioned", "global_mlp", "global_resmlp"]


def fit(ds, stacked: bool, threads: int, cfg: SurrogateConfig, seed: int = 0):
    from pdfs_train.surrogate.train import train_all

    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    models, info = train_all(ds, cfg, seed, kinds=tuple(KINDS), log=lambda *_: None, stacked=stacked)
    return models, info, time.perf_counter() - t0


def speed(ds, epochs: int, repeats: int, names: list[str]) -> dict:
    times: dict[str, list[float]] = {n: [] for n in names}
    rows = None
    for _ in range(repeats):
        for name in names:
            stacked, threads, over = SPEED_VARIANTS[name]
            cfg = surrogate_cfg(dict(over, max_epochs=epochs, patience=epochs))
            _, info, secs = fit(ds, stacked, threads, cfg)
            rows = sum(v["n_train"] for k in info.values() for v in k.values())
            times[name].append(secs)
    base = statistics.median(times[names[0]])
    out = {}
    for name in names:
        med = statistics.median(times[name])
        out[name] = {"seconds_median": round(med, 2), "seconds": [round(t, 2) for t in times[name]],
                     "rows_per_s": round(rows * epochs / med, 1), "vs_" + names[0]: round(base / med, 2)}
    return {"epochs": epochs, "repeats": repeats, "train_rows_all_networks": rows, "variants": out}


def accuracy(ds, name: str) -> dict:
    from pdfs_train.surrogate.train import report

    stacked, threads, over = ACCURACY_VARIANTS[name]
    cfg = surrogate_cfg(over)
    models, info, secs = fit(ds, stacked, threads, cfg)
    acc = report(models, ds, cfg)
    return {"config": over, "stacked": stacked, "threads": threads, "seconds": round(secs, 1),
            "epochs": {kind: {m: [v["epochs"], v["best_epoch"]] for m, v in f.items()} for kind, f in info.items()},
            "summary": summary(acc)}


def summary(acc: dict) -> dict:
    modes = ("const", "up", "down", "all")
    return {kind: {"r2_train": {m: _r(a["train"][m]["r2"]) for m in modes},
                   "r2_test": {m: _r(a["test"][m]["r2"]) for m in modes},
                   "mae_test": {m: _r(a["test"][m]["mae"]) for m in modes},
                   "drift_test": {k: {"pos_m": _r(v["pos_m"], 4), "yaw_deg": _r(v["yaw_deg"], 3),
                                      **{m: {"pos_m": _r(v[m]["pos_m"], 4), "yaw_deg": _r(v[m]["yaw_deg"], 3)}
                                         for m in modes[:3] if m in v}}
                                  for k, v in a["drift_test"].items()}}
            for kind, a in acc.items()}


def _r(x, n=4):
    return None if x is None else round(float(x), n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", required=True, help="a dataset.npz (`pdfs train dataset --config full`)")
    ap.add_argument("--epochs", type=int, default=3, help="epochs per network in the speed part")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--speed", nargs="*", default=list(SPEED_VARIANTS), choices=list(SPEED_VARIANTS),
                    help="speed variants (the first is the baseline of the ratios)")
    ap.add_argument("--accuracy", action="append", default=[], choices=list(ACCURACY_VARIANTS))
    ap.add_argument("--reference", help="a report.json whose surrogate stage is shown beside")
    ap.add_argument("--kinds", nargs="+", default=KINDS, choices=KINDS,
                    help="the models fitted (default all five networks; the pipeline's critical path is partitioned)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    KINDS[:] = args.kinds
    from pdfs_train.dataset import Dataset
    from pdfs_train.seeding import seed_everything

    seed_everything(0, threads=1)
    ds = Dataset.load(args.dataset)
    res = {"command": " ".join([".venv/bin/python", "bench/surrogate_fit_speed.py"] + (argv or sys.argv[1:])),
           "cpu": cpu_name(), "cpus": os.cpu_count(), "load_before": load_avg(), "torch": torch.__version__}
    t0 = time.perf_counter()
    if args.speed:
        res["speed"] = speed(ds, args.epochs, args.repeats, args.speed)
    res["accuracy"] = {name: accuracy(ds, name) for name in args.accuracy}
    if args.reference:
        st = json.loads(Path(args.reference).read_text())["stages"]["surrogate"]
        res["reference"] = {"report": args.reference, "wall_s": st.get("wall_s"), "summary": st["summary"],
                            "epochs": {kind: {m: [v["epochs"], v["best_epoch"]] for m, v in d["fit"].items()}
                                       for kind, d in st["detail"].items()}}
    res["load_after"] = load_avg()
    res["seconds"] = round(time.perf_counter() - t0, 1)
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        for name, v in res.get("speed", {}).get("variants", {}).items():
            print(f"{name:22s} {v['seconds_median']:8.2f} s  {v['rows_per_s']:10.1f} rows/s  "
                  f"x{list(v.values())[-1]}")
        for name, v in res["accuracy"].items():
            s = v["summary"]["partitioned"]
            print(f"{name}: {v['seconds']} s, R2 test {s['r2_test']}, MAE {s['mae_test']}")
        print(f"load {res['load_before']} -> {res['load_after']}, {res['cpu']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
