"""Recovery: trial logs from `pdfs emulate --plant hidden.toml` (five constants changed by 25-33 %
at once, and the IMU biases) give the hidden constants back through `pdfs plant fit` within 10 %
(measured within 1.5 % over 7 runs of 4 trials: docs/plant.md "Fitting the plant to a fish"), in
still water and under a current given to the fit (inflow 0.05 m/s); under a flow the fit is not
told of (a 0.2 Hz wave-maker) every log is flagged. The logs come from real `pdfs trial` runs
against `pdfs emulate` in fast mode, whose virtual timing depends on the host's, so a run's logs
are not bitwise repeatable; the seeds are fixed. bench/plant_fit_recovery.py is the longer
version."""

from __future__ import annotations

import json

import pytest

from pdfs_host import cli
from pdfs_host.fit_trials import PROTOCOL, run_trial
from pdfs_plant.overrides import load_overrides

HIDDEN = {"drag_scale": 0.6, "thrust_factor": 0.75, "added_mass_factor": 1.3, "servo_kp_nm_rad": 16.0,
          "electronics_idle_w": 2.0}
HIDDEN_IMU = {"accel_bias_m_s2": [0.15, -0.1, 0.2], "gyro_bias_rad_s": [0.01, -0.02, 0.03]}


def hidden_file(path):
    lines = [f"{k} = {v}" for k, v in HIDDEN.items()] + ["", "[imu]"]
    lines += [f"{k} = {v}" for k, v in HIDDEN_IMU.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.slow
@pytest.mark.parametrize("flow", ["", "inflow=0.05"])
def test_hidden_constants_come_back(flow, tmp_path, capsys):
    hidden = hidden_file(tmp_path / "hidden.toml")
    # the protocol of docs/plant.md: open-loop gaits across f and A, a turn; each ends with a
    # stop and coast; one log as MCAP, the others CSV
    logs = [run_trial(t, tmp_path, hidden, seed=20 + i, flow=flow, ext=".mcap" if t.mode == "onboard" else ".csv")
            for i, t in enumerate(PROTOCOL)]
    out = tmp_path / "fitted.toml"
    argv = ["plant", "fit", *map(str, logs), "--out", str(out), "--json"] + (["--flow", flow] if flow else [])
    assert cli.main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["not_informed"] == {} and doc["weak"] == [] and doc["flagged"] == {}
    for name, want in HIDDEN.items():
        got = doc["values"][name]
        assert abs(got / want - 1) < 0.10, (name, got, want)
        assert 0 < doc["sigma"][name] < 0.1 * want
    for key, want in HIDDEN_IMU.items():
        assert doc["imu"][key] == pytest.approx(want, abs=0.01 if key == "accel_bias_m_s2" else 0.006), key
    for channel, before in doc["residuals"]["before"].items():
        assert doc["residuals"]["after"][channel] <= before * 1.05, channel
    assert doc["residuals"]["after"]["power"] < 0.2 * doc["residuals"]["before"]["power"]
    assert all(abs(lg["clock_offset_s"]) < 0.005 for lg in doc["logs"])  # the emulator's clocks are one
    # the file holds the same values, and the emulator, sweep and training take it
    written = load_overrides(out)
    for name in HIDDEN:
        assert written.values[name] == pytest.approx(doc["values"][name], rel=1e-5)
    assert written.imu["gyro_bias_rad_s"] == pytest.approx(doc["imu"]["gyro_bias_rad_s"], abs=1e-6)


@pytest.mark.slow
def test_a_flow_the_fit_is_not_told_of_flags_every_log(tmp_path, capsys):
    """A 0.2 Hz wave-maker (lateral=0.2, random phase: it cannot be replayed) during the trials,
    fitted as still water: every log is flagged, in the JSON, the warnings and the TOML."""
    hidden = hidden_file(tmp_path / "hidden.toml")
    logs = [run_trial(t, tmp_path, hidden, seed=50 + i, flow="lateral=0.2") for i, t in enumerate(PROTOCOL)]
    out = tmp_path / "fitted.toml"
    assert cli.main(["plant", "fit", *map(str, logs), "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert sorted(doc["flagged"]) == sorted(map(str, logs))
    for lg in doc["logs"]:
        assert lg["track_misfit_m"] > 2 * lg["fix_noise_m"], lg
        assert f"warning: {lg['log']}: its track departs from the replay" in captured.err
    assert out.read_text().count("FLAGGED") == len(logs)
