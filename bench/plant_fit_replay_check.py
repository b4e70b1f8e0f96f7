"""How faithfully `pdfs plant fit` replays a trial log, against what the emulator really did
(docs/plant.md, "Fitting the plant to a fish", "The replay against the emulator's record").

Runs the fitting protocol (pdfs_host.fit_trials.PROTOCOL) against fresh `pdfs emulate --plant
HIDDEN` processes with `PDFS_EMU_SERVO_RECORD` set (the emulator writes each plant step: time,
pulses, setpoints, pose, body velocity), then replays each log with the TRUE hidden constants
and prints, per log: the largest error of the replay's servo setpoints (PCHIP of the 100 Hz
log onto 5 ms frames) against the emulator's, the error of the replay's start heading, and the
replay's largest position and heading error against the emulator's own track, once from the
replay's start (as the fit runs it) and once from the emulator's true start pose.

    .venv/bin/python bench/plant_fit_replay_check.py [--seed N] [--flow SPEC] [--keep DIR]
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

import pdfs_plant.fit as F
from pdfs_host.fit_trials import PROTOCOL, run_trial
from pdfs_host.log_series import series_from_log
from pdfs_plant import FlowSpec
from pdfs_plant.overrides import load_overrides

HIDDEN = ("drag_scale = 0.6\nthrust_factor = 0.75\nadded_mass_factor = 1.3\nservo_kp_nm_rad = 16.0\n"
          "electronics_idle_w = 2.0\n\n[imu]\naccel_bias_m_s2 = [0.15, -0.1, 0.2]\n"
          "gyro_bias_rad_s = [0.01, -0.02, 0.03]\n")


def check(log: Path, rec_path: Path, params, flow) -> dict:
    s = series_from_log(log)
    rec = np.genfromtxt(rec_path, delimiter=",", names=True)
    off, _ = F.clock_offset(s)
    t0, t1 = F.window_of(s, off)
    # the setpoints the replay drives, against the ones the emulator's servos got (same frames)
    starts = t0 + F.CHUNK_S * np.arange(int((t1 - t0) / F.CHUNK_S))
    sp = PchipInterpolator(s.t, s.setpoints, axis=0)(np.clip(starts - F.SETPOINT_LAG_S, s.t[0], s.t[-1]))
    j = np.searchsorted(rec["t"], starts - 1e-9)
    ok = j < len(rec)
    rsp = np.stack([rec["sp0"], rec["sp1"], rec["sp2"]], 1)
    sp_err = np.degrees(np.abs(sp[ok] - rsp[j[ok]]))
    # the emulator's true pose at the replay's start (after the step that ends at t0)
    k0 = int(np.searchsorted(rec["t"] + F.CHUNK_S, t0 - 1e-9))
    true0 = (float(rec["x"][k0]), float(rec["y"][k0]), float(rec["yaw"][k0]))
    rest = F.at_rest(s, off, t0)
    est0 = F.rest_pose(s, off, t0) if rest else None
    out = {"log": log.stem, "at_rest": rest, "sp_err_max_deg": float(sp_err.max()),
           "sp_err_mean_deg": float(sp_err.mean()),
           "start_yaw_err_deg": math.degrees(est0[2] - true0[2]) if est0 else math.nan}
    yaw_true = np.unwrap(rec["yaw"])
    tp = rec["t"] + F.CHUNK_S
    orig = F.rest_pose
    for label in ("replay_start", "true_start"):
        if label == "true_start":
            F.rest_pose = lambda *a: true0  # noqa: E731
        try:
            rp = F.replay(params, s, off, flow)
        finally:
            F.rest_pose = orig
        sel = (tp >= rp.g[0]) & (tp <= rp.g[-1])
        e = np.hypot(np.interp(tp[sel], rp.g, rp.pose[:, 0]) - rec["x"][sel],
                     np.interp(tp[sel], rp.g, rp.pose[:, 1]) - rec["y"][sel])
        ey = np.degrees(np.abs(np.interp(tp[sel], rp.g, rp.pose[:, 2]) - yaw_true[sel]))
        out[label] = {"pos_mm": 1e3 * float(e.max()), "yaw_deg": float(ey.max()),
                      "seconds": float(tp[sel][-1] - tp[sel][0])}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--flow", default="", help="the tank's flow (the emulator's and the replay's)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the logs and records in DIR")
    args = ap.parse_args()
    flow = FlowSpec.parse(args.flow) if args.flow else None
    with tempfile.TemporaryDirectory(prefix="pdfs-replay-check-") as tmp:
        d = args.keep or Path(tmp)
        d.mkdir(parents=True, exist_ok=True)
        hidden = d / "hidden.toml"
        hidden.write_text(HIDDEN)
        params = load_overrides(hidden).params()
        for i, trial in enumerate(PROTOCOL):
            rec = d / f"{trial.name}.rec.csv"
            os.environ["PDFS_EMU_SERVO_RECORD"] = str(rec)
            try:
                log = run_trial(trial, d, hidden, args.seed + i, args.flow)
            finally:
                del os.environ["PDFS_EMU_SERVO_RECORD"]
            r = check(log, rec, params, flow)
            print(f"{r['log']:<18} rest {str(r['at_rest']):<5} setpoints max {r['sp_err_max_deg']:.3f} deg "
                  f"(mean {r['sp_err_mean_deg']:.4f}); start yaw {r['start_yaw_err_deg']:+.2f} deg; "
                  f"replay: {r['replay_start']['pos_mm']:.1f} mm {r['replay_start']['yaw_deg']:.2f} deg, "
                  f"from the true start: {r['true_start']['pos_mm']:.1f} mm {r['true_start']['yaw_deg']:.2f} deg "
                  f"over {r['true_start']['seconds']:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
