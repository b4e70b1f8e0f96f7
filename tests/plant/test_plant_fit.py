"""`pdfs plant fit` (pdfs_plant.fit, pdfs_host.log_series): files that are not trial logs
are refused, logs that cannot inform a constant say so, and the clocks are aligned, on
synthetic series from a FishPlant. The recovery of a hidden fish's constants is
tests/plant/test_plant_fit_recovery.py (end to end, against `pdfs emulate --plant`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdfs_host import cli
from pdfs_host.errors import PdfsError
from pdfs_host.log_series import series_from_log
from pdfs_host.trial_log import write_rows
from pdfs_plant import FishPlant, PlantParams
from pdfs_plant.fit import FIT_DEFAULT, LogSeries, clock_offset, fit

META = {"format": "pdfs-trial-log-1", "accel_lsb_per_g": 8192, "gyro_lsb_per_dps_x10": 655, "mode": "open-loop"}


def synthetic(params: PlantParams, f_hz: float, amp_deg: float, seconds: float, seed: int,
              tracker_lag_s: float = 0.0, emulator: bool = False, stop_s: float = math.inf, flow=None) -> LogSeries:
    """A log-like series from a FishPlant at `params` (5 ms servo frames, telemetry at 100 Hz,
    fixes at 50 Hz with 2 mm / 0.01 rad noise, IMU noise, tracker clock = board + lag); the gait
    starts at board time 0.5 s and stops (0.3 s ramp, then coasting) at stop_s; `flow` is the
    tank's (FlowSpec)."""
    rng = np.random.default_rng(seed)
    plant = FishPlant(params=params, seed=seed, flow=flow)
    plant.reset(seed=seed, pose=(1.0, 0.5, 0.3))
    a = math.radians(amp_deg)

    def setpoint(tk):
        ramp = min(1.0, max(0.0, (tk - 0.5) / 0.5), max(0.0, 1.0 - (tk - stop_s) / 0.3)) if f_hz else 0.0
        ph = 2 * math.pi * f_hz * max(tk - 0.5, 0.0)
        return (0.3 * ramp * a * math.sin(ph), 0.6 * ramp * a * math.sin(ph - 0.9), ramp * a * math.sin(ph - 1.8))

    t, sp_log, acc, gyr, pw, fix = [], [], [], [], [], []
    e_prev, p_last = plant.energy_j, plant.power_w()
    for k in range(int(round(seconds / 0.005))):
        tk = 0.2 + k * 0.005  # board time = plant time + 0.2
        if k % 2 == 0:
            # the board's timing (fit.SETPOINT_LAG_S, SENSOR_LAG_S): a sample at tk reports the
            # setpoint latched for the next frame, the IMU now and the power of the last chunk
            t.append(tk)
            sp_log.append(setpoint(tk + 0.005))
            sf, w = plant.imu_truth()
            acc.append(sf + [0.1, -0.05, 0.02] + rng.normal(0, 0.03, 3))
            gyr.append(w + [0.01, 0.0, -0.02] + rng.normal(0, 7e-4, 3))
            pw.append(p_last)
        plant.step(setpoint(tk), 5)
        p_last, e_prev = (plant.energy_j - e_prev) / 0.005, plant.energy_j
        if k % 4 == 3:
            x, y, yaw = plant.pose()
            fix.append((plant.t + 0.2 + tracker_lag_s, x + rng.normal(0, 0.002), y + rng.normal(0, 0.002),
                        yaw + rng.normal(0, 0.01)))
    fix = np.array(fix)
    return LogSeries(name=f"synthetic-{f_hz:g}Hz", t=np.array(t), setpoints=np.array(sp_log), accel=np.array(acc),
                     gyro=np.array(gyr), power=np.array(pw), fix_t=fix[:, 0], fix_xy=fix[:, 1:3],
                     fix_yaw=np.unwrap(fix[:, 3]), emulator=emulator)


def test_files_that_are_not_trial_logs_are_refused(tmp_path):
    txt = tmp_path / "notes.txt"
    txt.write_text("hello\n")
    csv = tmp_path / "other.csv"
    csv.write_text("a,b\n1,2\n")
    nometa = tmp_path / "nometa.csv"
    write_rows(nometa, {"format": "something-else"}, [{"kind": "host", "host_t": 0.0, "note": "x"}])
    short = tmp_path / "short.csv"
    write_rows(short, META, [{"kind": "tel", "host_t": 0.0, "board_t": 1.0 + 0.01 * i, "accel_x": 0, "accel_y": 0,
                              "accel_z": 8192, "gyro_x": 0, "gyro_y": 0, "gyro_z": 0, "power_mw": 1600,
                              "setpoint0_cdeg": 0, "setpoint1_cdeg": 0, "setpoint2_cdeg": 0} for i in range(50)])
    for path, words in ((txt, "extension '.txt'"), (csv, "not a pdfs trial log"),
                        (nometa, "not a pdfs trial log"), (short, "only 0.49 s of telemetry"),
                        (tmp_path / "missing.csv", "does not exist")):
        with pytest.raises(PdfsError) as exc:
            series_from_log(path)
        assert words in str(exc.value), (path, str(exc.value))
    out = tmp_path / "fit.toml"
    assert cli.main(["plant", "fit", str(csv), "--out", str(out)]) != 0 and not out.exists()


@pytest.mark.parametrize("argv, words", [
    (["--flow", "inflow=0.05,gust=0.2"], "only a steady inflow"),
    (["--flow", "lateral=0.2"], "only a steady inflow"),
    (["--flow", "inflow=x"], "--flow"),
    (["--params", "drag_scale,mass"], "--params: mass cannot be fitted"),
    (["--max-evals", "0"], "--max-evals 0"),
])
def test_bad_options_are_one_clear_line(argv, words, tmp_path, capsys):
    out = tmp_path / "fit.toml"
    assert cli.main(["plant", "fit", str(tmp_path / "x.csv"), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("pdfs: error: ") and words in err[0] and not out.exists()


def test_clock_offset_is_found_from_the_heading():
    s = synthetic(PlantParams(), 3.0, 20.0, 4.0, seed=1, tracker_lag_s=0.137)
    lag, corr = clock_offset(s)
    assert corr > 0.95 and lag == pytest.approx(0.137, abs=0.003)


def test_a_fish_at_rest_informs_only_the_electronics():
    s = synthetic(PlantParams(electronics_idle_w=1.9), 0.0, 0.0, 3.0, seed=2, emulator=True)
    res = fit([s], names=FIT_DEFAULT)
    assert set(res.not_informed) == {"drag_scale", "thrust_factor", "added_mass_factor", "servo_kp_nm_rad"}
    assert all("held at" in why for why in res.not_informed.values())
    assert res.names == ("electronics_idle_w",)
    assert res.values["electronics_idle_w"] == pytest.approx(1.9, rel=0.01)
    assert res.values["drag_scale"] == PlantParams().drag_scale
    assert res.imu["accel_bias_m_s2"] == pytest.approx([0.1, -0.05, 0.02], abs=0.01)


def test_the_command_prints_and_writes_a_resting_fish(tmp_path, capsys):
    """A synthetic log file (as `pdfs trial` writes it) of a fish at rest: the table names the
    uninformed constants, the electronics and IMU biases are fitted, the TOML holds them."""
    from pdfs_plant.overrides import load_overrides
    from pdfs_plant.sensors import G

    s = synthetic(PlantParams(electronics_idle_w=1.8), 0.0, 0.0, 3.0, seed=5, emulator=True)
    rows = []
    for i, t in enumerate(s.t):
        a = np.round(s.accel[i] / G * 8192).astype(int)
        g = np.round(np.degrees(s.gyro[i]) * 65.5).astype(int)
        rows.append({"kind": "tel", "host_t": float(t), "board_t": float(t), "accel_x": int(a[0]), "accel_y": int(a[1]),
                     "accel_z": int(a[2]), "gyro_x": int(g[0]), "gyro_y": int(g[1]), "gyro_z": int(g[2]),
                     "power_mw": int(round(s.power[i] * 1000)), "setpoint0_cdeg": 0, "setpoint1_cdeg": 0,
                     "setpoint2_cdeg": 0})
    for t, (x, y), yaw in zip(s.fix_t, s.fix_xy, s.fix_yaw):
        rows.append({"kind": "fix", "host_t": float(t), "fix_t": float(t), "x_m": float(x), "y_m": float(y),
                     "yaw_rad": float(yaw)})
    rows.sort(key=lambda r: r["host_t"])
    log = tmp_path / "rest.csv"
    write_rows(log, {**META, "emulator": True}, rows)
    out = tmp_path / "fish.toml"
    assert cli.main(["plant", "fit", str(log), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "drag_scale" in text and "not informed" in text and "electronics_idle_w" in text
    assert "residual (RMS)" in text and f"wrote {out}" in text
    written = load_overrides(out)
    assert set(written.values) == {"electronics_idle_w"}
    assert written.values["electronics_idle_w"] == pytest.approx(1.8, rel=0.01)
    assert written.imu["accel_bias_m_s2"] == pytest.approx([0.1, -0.05, 0.02], abs=0.01)
    assert "not informed by these logs (kept at the prior): drag_scale" in out.read_text()


def test_a_log_under_a_flow_the_fit_does_not_know_is_flagged():
    """The track of a fish swimming in a 0.05 m/s current departs from a still-water replay by
    several times its fixes' noise: flagged, with what to do; replayed in that current it is not."""
    from pdfs_plant import FlowSpec

    flow = FlowSpec.parse("inflow=0.05")
    s = synthetic(PlantParams(), 3.0, 20.0, 6.0, seed=3, emulator=True, flow=flow)
    unknown = fit([s], names=("thrust_factor",), max_nfev=4)
    assert list(unknown.flagged) == [s.name]
    assert "a current the fit does not know (give it with --flow)" in unknown.flagged[s.name]
    lg = unknown.logs[0]
    assert lg["track_misfit_m"] > 2 * lg["fix_noise_m"], lg
    known = fit([s], names=("thrust_factor",), max_nfev=4, flow=flow)
    assert known.flagged == {} and known.logs[0]["track_misfit_m"] < 1.5 * known.logs[0]["fix_noise_m"]
    # the fixes' own noise (2 mm, 0.01 rad in `synthetic`) comes back from their second differences
    from pdfs_plant.fit import fix_noise

    sig_p, sig_yaw = fix_noise(s)
    assert sig_p == pytest.approx(0.002, rel=0.15) and sig_yaw == pytest.approx(0.01, rel=0.25)
