"""A trial log as the time series a plant fit replays (`pdfs plant fit`, pdfs_plant.fit).

From the rows of `trial_log.read_log`: the telemetry (board time; joint setpoints, IMU and
bus power in SI units, from the INFO scales the log's metadata holds) and the tracker fixes
(the tracker's own clock, tank frame, yaw unwrapped). Board time restarts at a reset: only
the longest stretch of telemetry without one is kept (`note` says so).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pdfs_host.errors import EXIT_USAGE, PdfsError
from pdfs_host.trial_log import read_log

G = 9.80665  # the MPU-6050's g (pdfs_plant.sensors.G)
MIN_SECONDS = 2.0
MIN_FIXES = 50


def _refuse(path: Path, why: str) -> PdfsError:
    return PdfsError(f"{path}: {why}", hint="pass trial logs written by `pdfs trial --log` (.csv with its "
                                            ".meta.json, or .mcap)", exit_code=EXIT_USAGE)


def series_from_log(path: str | Path):
    """A `pdfs_plant.fit.LogSeries` of the log at `path`; PdfsError when the file is not a
    trial log or holds too little to fit (under 2 s of telemetry or 50 fixes)."""
    from pdfs_plant.fit import LogSeries

    p = Path(path)
    log = read_log(p)
    if log.meta.get("format") != "pdfs-trial-log-1":
        raise _refuse(p, "not a pdfs trial log (its metadata has no format pdfs-trial-log-1)")
    try:
        a_lsb = float(log.meta["accel_lsb_per_g"])
        g_lsb = float(log.meta["gyro_lsb_per_dps_x10"]) / 10.0
    except (KeyError, TypeError, ValueError):
        raise _refuse(p, "the metadata lacks the IMU scales (accel_lsb_per_g, gyro_lsb_per_dps_x10)") from None
    need = ("board_t", "accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z", "power_mw",
            "setpoint0_cdeg", "setpoint1_cdeg", "setpoint2_cdeg")
    tel = [r for r in log.rows if r.get("kind") == "tel" and all(k in r for k in need)]
    fixes = [r for r in log.rows if r.get("kind") == "fix" and all(k in r for k in ("fix_t", "x_m", "y_m", "yaw_rad"))]
    if not tel:
        raise _refuse(p, "no telemetry rows")
    tel.sort(key=lambda r: (r.get("host_t", 0.0)))
    # board time restarts at a reset: split there and keep the longest stretch
    segments, start = [], 0
    for i in range(1, len(tel)):
        if tel[i]["board_t"] < tel[i - 1]["board_t"] - 1e-6:
            segments.append((start, i))
            start = i
    segments.append((start, len(tel)))
    a, b = max(segments, key=lambda s: tel[s[1] - 1]["board_t"] - tel[s[0]]["board_t"])
    note = "" if len(segments) == 1 else f"board reset: kept {b - a} of {len(tel)} telemetry rows"
    tel = sorted(tel[a:b], key=lambda r: r["board_t"])
    t = np.array([r["board_t"] for r in tel])
    keep = np.concatenate([[True], np.diff(t) > 1e-7])
    tel = [r for r, k in zip(tel, keep) if k]
    t = t[keep]
    if t[-1] - t[0] < MIN_SECONDS:
        raise _refuse(p, f"only {t[-1] - t[0]:.2f} s of telemetry (a fit needs {MIN_SECONDS:g} s or more)")
    col = lambda *ks: np.array([[r[k] for k in ks] for r in tel], dtype=float)  # noqa: E731
    setpoints = np.radians(col("setpoint0_cdeg", "setpoint1_cdeg", "setpoint2_cdeg") / 100.0)
    accel = col("accel_x", "accel_y", "accel_z") / a_lsb * G
    gyro = np.radians(col("gyro_x", "gyro_y", "gyro_z") / g_lsb)
    power = col("power_mw")[:, 0] / 1000.0
    fixes.sort(key=lambda r: r["fix_t"])
    ft = np.array([r["fix_t"] for r in fixes], dtype=float)
    fkeep = np.concatenate([[True], np.diff(ft) > 1e-7]) if len(ft) else np.zeros(0, bool)
    fixes = [r for r, k in zip(fixes, fkeep) if k]
    if len(fixes) < MIN_FIXES:
        raise _refuse(p, f"only {len(fixes)} tracker fixes (a fit needs {MIN_FIXES} or more)")
    fix_t = np.array([r["fix_t"] for r in fixes])
    xy = np.array([[r["x_m"], r["y_m"]] for r in fixes])
    yaw = np.unwrap(np.array([r["yaw_rad"] for r in fixes]))
    if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(yaw)) and math.isfinite(float(power.sum()))):
        raise _refuse(p, "non-finite values in fixes or telemetry")
    return LogSeries(name=str(p), t=t, setpoints=setpoints, accel=accel, gyro=gyro, power=power,
                     fix_t=fix_t, fix_xy=xy, fix_yaw=yaw, mode=str(log.meta.get("mode", "")),
                     emulator=bool(log.meta.get("emulator", False)), note=note)
