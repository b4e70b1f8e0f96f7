"""PlantParams overrides TOML (pdfs_plant.overrides): parsing, refusals, the round trip,
and the commands and config that take one (`pdfs plant sweep --plant`, `pdfs emulate --plant`,
`task.plant_file`)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from pdfs_host import cli
from pdfs_plant import PlantParams
from pdfs_plant.overrides import (FIELD_RANGES, OverridesError, format_overrides, load_overrides,
                                        parse_overrides)


def test_values_and_imu_table_are_read():
    ov = parse_overrides('drag_scale = 0.61\nservo_kp_nm_rad = 18\nwave_drag = false\n'
                         '[imu]\naccel_bias_m_s2 = [0.1, -0.2, 0.05]\ngyro_bias_rad_s = [0.01, 0, -0.02]\n')
    p = ov.params()
    assert p.drag_scale == 0.61 and p.servo_kp_nm_rad == 18.0 and isinstance(p.servo_kp_nm_rad, float)
    assert p.wave_drag is False and p.thrust_factor == PlantParams().thrust_factor
    assert ov.imu == {"accel_bias_m_s2": (0.1, -0.2, 0.05), "gyro_bias_rad_s": (0.01, 0.0, -0.02)}


@pytest.mark.parametrize("text, words", [
    ("drag_scal = 0.6", "drag_scal: not a PlantParams field"),
    ('drag_scale = "big"', "drag_scale: must be a number"),
    ("drag_scale = 0.0", "drag_scale: 0 is outside its range"),
    ("servo_kp_nm_rad = 1e9", "servo_kp_nm_rad: 1e+09 is outside its range"),
    ("wave_drag = 1", "wave_drag: must be true or false"),
    ("force_update_steps = 2.5", "force_update_steps: must be an integer"),
    ("drag_scale = nan", "drag_scale: must be finite"),
    ('integrator = "rk4"', "integrator: must be one of"),
    ("[imu]\ngyro_bias_rad_s = [1, 2]", "imu.gyro_bias_rad_s: must be a list of 3"),
    ("[imu]\nbias = [1, 2, 3]", "imu.bias: unknown key"),
    ("drag_scale = ", "not valid TOML"),
])
def test_bad_files_are_refused_naming_the_field(text, words):
    with pytest.raises(OverridesError) as exc:
        parse_overrides(text, "fish.toml")
    msg = str(exc.value)
    assert words in msg and msg.startswith("fish.toml") and "\n" not in msg


def test_every_float_field_has_a_range_holding_its_default():
    for name, v in PlantParams().to_dict().items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            lo, hi = FIELD_RANGES[name]
            assert lo <= v <= hi, name


def test_format_round_trips(tmp_path):
    values = {"drag_scale": 0.6123456789, "thrust_factor": 0.75, "electronics_idle_w": 2.0}
    imu = {"accel_bias_m_s2": [0.15, -0.1, 0.2], "gyro_bias_rad_s": [0.01, -0.02, 0.03]}
    text = format_overrides(values, imu, {"drag_scale": "+- 0.01"}, ["fitted"])
    assert text.splitlines()[:2] == ["# fitted", "drag_scale = 0.612346  # +- 0.01"]
    f = tmp_path / "fish.toml"
    f.write_text(text)
    ov = load_overrides(f)
    assert ov.values == {"drag_scale": 0.612346, "thrust_factor": 0.75, "electronics_idle_w": 2.0}
    assert ov.imu["gyro_bias_rad_s"] == (0.01, -0.02, 0.03)


def test_sweep_takes_the_file(tmp_path, capsys):
    slow = tmp_path / "draggy.toml"
    slow.write_text("drag_scale = 0.9\n")
    args = ["plant", "sweep", "--json", "--f", "3", "--amp", "20", "--duration", "2"]
    assert cli.main(args) == 0
    shipped = json.loads(capsys.readouterr().out)[0]
    assert cli.main(args + ["--plant", str(slow)]) == 0
    draggy = json.loads(capsys.readouterr().out)[0]
    assert draggy["speed_m_s"] < 0.95 * shipped["speed_m_s"]


@pytest.mark.parametrize("cmd", [["plant", "sweep"], ["emulate", "--volatile-flash"]])
def test_commands_refuse_a_bad_file_in_one_line(cmd, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("drag_scale = -1\n")
    assert cli.main(cmd + ["--plant", str(bad)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("pdfs: error: --plant:") and "drag_scale" in err[0] and "outside its range" in err[0]


def test_emulator_refuses_a_dt_its_chunks_cannot_hold(tmp_path, capsys):
    f = tmp_path / "dt.toml"
    f.write_text("dt = 0.0007\n")
    assert cli.main(["emulate", "--volatile-flash", "--plant", str(f)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert "dt 0.0007 s does not divide" in err[0]


def test_emulator_plant_uses_the_file(tmp_path):
    from pdfs_host.emulator.plant_coupling import PlantCoupling

    f = tmp_path / "fish.toml"
    f.write_text("servo_kp_nm_rad = 16\n[imu]\ngyro_bias_rad_s = [0.01, -0.02, 0.03]\n")
    ov = load_overrides(f)
    pc = PlantCoupling(seed=0, params=ov.params(), imu_bias=ov.imu)
    assert pc.plant.params.servo_kp_nm_rad == 16.0
    assert pc.imu_model.gyro_bias.tolist() == [0.01, -0.02, 0.03]
    assert PlantCoupling(seed=0).imu_model.gyro_bias.tolist() != [0.01, -0.02, 0.03]


def test_training_config_takes_the_file(tmp_path):
    from pdfs_train.config import ConfigError, TrainConfig
    from pdfs_train.envs.plant_env import PlantVecEnv

    f = tmp_path / "fish.toml"
    f.write_text("drag_scale = 0.61\n")
    cfg = TrainConfig.from_dict({"task": {"plant_file": str(f)}}).validate()
    assert cfg.task.plant_params().drag_scale == 0.61
    env = PlantVecEnv(1, cfg.task, seed=0)
    assert env.sim.params.drag_scale == 0.61
    assert PlantVecEnv(1, TrainConfig().task, seed=0).sim.params.drag_scale == PlantParams().drag_scale
    f.write_text("drag_scale = 61\n")
    with pytest.raises(ConfigError, match="task.plant_file: .*drag_scale: 61 is outside its range"):
        TrainConfig.from_dict({"task": {"plant_file": str(f)}}).validate()


def test_training_config_chooses_the_integrator(tmp_path):
    """task.integrator: "" keeps the plant's own (the shipped plant's implicitfast, or the
    file's), a name replaces it on top of plant_file; anything else is refused in one line."""
    from pdfs_train.config import ConfigError, TrainConfig
    from pdfs_train.envs.plant_env import PlantVecEnv

    assert TrainConfig().task.plant_params() is None
    cfg = TrainConfig.from_dict({"task": {"integrator": "euler"}}).validate()
    assert cfg.task.plant_params() == dataclasses.replace(PlantParams(), integrator="euler")
    assert PlantVecEnv(1, cfg.task, seed=0).sim.params.integrator == "euler"
    f = tmp_path / "fish.toml"
    f.write_text("drag_scale = 0.61\n")
    both = TrainConfig.from_dict({"task": {"plant_file": str(f), "integrator": "euler"}}).validate().task.plant_params()
    assert (both.drag_scale, both.integrator) == (0.61, "euler")
    with pytest.raises(ConfigError, match="task.integrator must be '' .* or one of implicitfast, euler, got 'rk4'"):
        TrainConfig.from_dict({"task": {"integrator": "rk4"}}).validate()


def test_dataset_records_the_fitted_fish(tmp_path):
    import dataclasses

    import numpy as np

    from pdfs_train.config import quick_config
    from pdfs_train.dataset import record

    cfg = quick_config()
    cfg.dataset = dataclasses.replace(cfg.dataset, n_episodes=4, cycles_per_episode=3, n_fish=4, flow_fraction=0.0)
    shipped = record(cfg, log=lambda s: None)
    f = tmp_path / "draggy.toml"
    f.write_text("drag_scale = 1.5\n")
    cfg.task = dataclasses.replace(cfg.task, plant_file=str(f))
    draggy = record(cfg, log=lambda s: None)
    dist = lambda d: np.linalg.norm(d.pose[:, -1, :2] - d.pose[:, 0, :2], axis=1)  # noqa: E731
    assert np.all(dist(draggy) < dist(shipped))
