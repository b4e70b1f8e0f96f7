"""How well `pdfs plant fit` recovers a hidden fish, by number of trials (docs/plant.md, "Fitting
the plant to a fish").

Runs the fitting protocol (pdfs_host.fit_trials.PROTOCOL plus two more gaits) against fresh
`pdfs emulate --plant HIDDEN` processes, then fits the first 1, 2, 4 and 6 logs and prints each
constant's relative error and its stated one-sigma uncertainty, the residuals and the time.

    .venv/bin/python bench/plant_fit_recovery.py [--flow SPEC] [--seed N] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from pdfs_host.fit_trials import PROTOCOL, Trial, run_trial
from pdfs_host.log_series import series_from_log
from pdfs_plant import FlowSpec
from pdfs_plant.fit import FIT_DEFAULT, fit
from pdfs_plant.params import PlantParams

HIDDEN = {"drag_scale": 0.6, "thrust_factor": 0.75, "added_mass_factor": 1.3, "servo_kp_nm_rad": 16.0,
          "electronics_idle_w": 2.0}
IMU = {"accel_bias_m_s2": [0.15, -0.1, 0.2], "gyro_bias_rad_s": [0.01, -0.02, 0.03]}
MORE = (Trial("gait_2hz_25deg", "open-loop", "1.0", 5.0, "2,25"), Trial("gait_5hz_10deg", "open-loop", "1.0", 5.0, "5,10"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flow", default="", help="flow of the tank (both the emulator and the fit)")
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    flow = FlowSpec.parse(args.flow) if args.flow else None
    rows = []
    with tempfile.TemporaryDirectory(prefix="pdfs-fit-bench-") as tmp:
        d = Path(tmp)
        hidden = d / "hidden.toml"
        hidden.write_text("\n".join(f"{k} = {v}" for k, v in HIDDEN.items()) + "\n\n[imu]\n"
                          + "\n".join(f"{k} = {v}" for k, v in IMU.items()) + "\n")
        t0 = time.perf_counter()
        trials = PROTOCOL + MORE
        logs = [run_trial(t, d, hidden, args.seed + i, args.flow) for i, t in enumerate(trials)]
        t_logs = time.perf_counter() - t0
        series = [series_from_log(p) for p in logs]
        for n in (1, 2, 4, 6):
            t1 = time.perf_counter()
            res = fit(series[:n], names=FIT_DEFAULT, base=PlantParams(), flow=flow)
            row = {"trials": [t.name for t in trials[:n]], "seconds": round(time.perf_counter() - t1, 1),
                   "evaluations": res.nfev, "not_informed": sorted(res.not_informed), "weak": list(res.weak),
                   "rel_error": {k: round(res.values[k] / v - 1, 4) for k, v in HIDDEN.items()},
                   "rel_sigma": {k: round(res.sigma[k] / res.values[k], 4) for k in res.names},
                   "imu_error": {k: [round(a - b, 4) for a, b in zip(res.imu[k], v)] for k, v in IMU.items()},
                   "rms_before": res.rms_before, "rms_after": res.rms_after}
            rows.append(row)
            if not args.json:
                errs = "  ".join(f"{k} {100 * e:+.1f}%" + (f" (+-{100 * row['rel_sigma'][k]:.1f})" if k in row["rel_sigma"] else " (n.i.)")
                                 for k, e in row["rel_error"].items())
                print(f"{n} trial(s), {row['seconds']} s, {res.nfev} evals: {errs}", flush=True)
    out = {"flow": args.flow or "none", "seed": args.seed, "logs_s": round(t_logs, 1), "fits": rows}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"(logs: {len(logs)} trials in {t_logs:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
