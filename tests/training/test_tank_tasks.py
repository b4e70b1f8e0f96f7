"""The whole-tank task distribution (envs/tank_tasks.py): ranges per class, the class weights,
determinism through the one seeding path, containment in the tank, and leaving the tank."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pdfs_train.config import TASK_CLASSES, ConfigError, TankConfig, TaskConfig, TrainConfig, full_config, load_config
from pdfs_train.envs import tank_tasks
from pdfs_train.envs.task import sample_tasks
from pdfs_train.seeding import np_rng


def tank_task(**tank) -> TaskConfig:
    return dataclasses.replace(TaskConfig(), distribution="tank", tank=dataclasses.replace(TankConfig(), **tank))


def draw(n=4000, seed=3, task=None, classes=None):
    return sample_tasks(n, task or tank_task(), np_rng(seed, "test-tank"), classes=classes)


def test_each_class_keeps_its_bearing_distance_and_horizon_ranges():
    k = TankConfig()
    tk = draw()
    D = np.hypot(tk["target_x"], tk["target_y"])
    b = np.degrees(np.abs(np.arctan2(tk["target_y"], tk["target_x"])))
    T = tk["horizon"]
    assert (T >= k.horizon_min - 1e-9).all() and (T <= k.horizon_max + 1e-9).all()
    bearing = {"ahead": (0, 45), "beside": (45, 135), "behind": (135, 180)}
    for i, name in enumerate(TASK_CLASSES):
        m = tk["task_class"] == i
        assert m.sum() > 600, name                       # weights 0.2 each over 4000 draws
        if name in bearing:
            lo, hi = bearing[name]
            assert b[m].min() >= lo - 1e-9 and b[m].max() <= hi + 1e-9, name
            assert D[m].min() >= k.dist_near - 1e-9 and D[m].max() <= k.dist_max + 1e-9
            v_lo, v_hi = TaskConfig().feasible_speed
            # every far task leaves time to turn to the bearing and swim there
            assert (T[m] >= np.minimum(k.horizon_max, D[m] / v_hi + np.radians(b[m]) / k.turn_rate) - 1e-9).all()
        elif name == "near_slow":
            assert D[m].min() >= k.near_min - 1e-9 and D[m].max() <= k.dist_near + 1e-9
            assert (D[m] / T[m]).max() < 0.105                 # below the slowest cruise
            assert b[m].max() > 170 and b[m].min() < 10         # any bearing
        else:
            assert (D[m] == 0).all()
    assert b[tk["task_class"] == TASK_CLASSES.index("behind")].max() > 179


def test_class_weights_pick_the_classes():
    tk = draw(task=tank_task(class_weights={"behind": 3.0, "station": 1.0}))
    counts = np.bincount(tk["task_class"], minlength=len(TASK_CLASSES))
    assert counts[TASK_CLASSES.index("ahead")] == 0 and counts[TASK_CLASSES.index("near_slow")] == 0
    assert abs(counts[TASK_CLASSES.index("behind")] / len(tk["horizon"]) - 0.75) < 0.03


def test_same_seed_same_tasks_other_seed_other_tasks():
    a, b, c = draw(seed=5), draw(seed=5), draw(seed=6)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["horizon"], c["horizon"])


def test_start_and_target_lie_inside_the_tank_with_the_margin():
    for size, dist_max in (((4.0, 3.0), 2.5), ((2.0, 1.0), 1.4)):
        task = tank_task(size=size, dist_max=dist_max)
        tk = draw(task=task)
        half = np.array(size) / 2 - task.tank.margin
        st = tk["start"]
        c, s = np.cos(st[:, 2]), np.sin(st[:, 2])
        target = st[:, :2] + np.stack([c * tk["target_x"] - s * tk["target_y"], s * tk["target_x"] + c * tk["target_y"]], 1)
        assert (np.abs(st[:, :2]) <= half + 1e-9).all()
        assert (np.abs(target) <= half + 1e-9).all()
        assert np.abs(st[:, 2]).max() <= math.pi


def test_given_classes_are_kept_in_order():
    cls = np.repeat(np.arange(len(TASK_CLASSES)), 3)
    tk = draw(n=len(cls), classes=cls)
    np.testing.assert_array_equal(tk["task_class"], cls)
    with pytest.raises(ValueError, match="classes"):
        draw(n=4, classes=[0, 1, 2, 9])
    with pytest.raises(ValueError, match="tank"):
        sample_tasks(3, TaskConfig(), np_rng(0, "x"), classes=[0, 0, 0])


def test_a_share_of_ahead_tasks_is_mixed_into_training_draws_only():
    base = TaskConfig()
    tk = draw(task=tank_task(ahead_tasks_share=0.3))
    from pdfs_train.envs.task import horizon_bounds

    D = np.hypot(tk["target_x"], tk["target_y"])
    narrow = (tk["target_x"] >= base.dist_min) & (tk["target_x"] <= base.dist_max) & \
        (np.abs(tk["target_y"]) <= base.lateral_max) & (tk["horizon"] <= base.horizon_max)
    # the tank's own ahead tasks reach 45 deg and 2.5 m; about 30 % of all draws are section 4's
    ahead = tk["task_class"] == TASK_CLASSES.index("ahead")
    assert abs(ahead.mean() - (0.3 + 0.7 * 0.2)) < 0.03
    assert narrow.mean() > 0.3 - 0.03
    lo, hi = horizon_bounds(D[narrow], base)
    assert (tk["horizon"][narrow] >= lo - 1e-9).all() and (tk["horizon"][narrow] <= hi + 1e-9).all()
    # every task, mixed in or not, is placed inside the tank's margins
    half = np.array(TankConfig().size) / 2 - TankConfig().margin
    assert (np.abs(tk["start"][:, :2]) <= half + 1e-9).all()
    # all of them at share 1; the same seed gives the same draw; an evaluation's draw by class
    # (given classes) never mixes
    one = draw(task=tank_task(ahead_tasks_share=1.0))
    assert (one["task_class"] == TASK_CLASSES.index("ahead")).all() and (one["target_x"] >= base.dist_min).all()
    again = draw(task=tank_task(ahead_tasks_share=0.3))
    for key in tk:
        np.testing.assert_array_equal(tk[key], again[key])
    cls = np.repeat(np.arange(len(TASK_CLASSES)), 40)
    np.testing.assert_array_equal(draw(n=len(cls), classes=cls, task=tank_task(ahead_tasks_share=1.0))["horizon"],
                                  draw(n=len(cls), classes=cls)["horizon"])


def test_the_ahead_default_is_unchanged():
    """The presets keep the shipped policy's tasks."""
    assert full_config().task.distribution == "ahead" and load_config("quick").task.distribution == "ahead"
    tk = sample_tasks(500, TaskConfig(), np_rng(0, "x"))
    assert set(tk) == {"target_x", "target_y", "horizon"}
    assert tk["target_x"].min() >= 0.5 and np.abs(tk["target_y"]).max() <= 0.3


def test_tank_config_errors_name_the_field(tmp_path):
    bad = tmp_path / "t.toml"
    bad.write_text('base = "quick"\n[task]\ndistribution = "tank"\n[task.tank]\nsize = [2.0, 1.0]\n')
    with pytest.raises(ConfigError, match="dist_max 2.5 m does not fit"):
        load_config(bad)
    bad.write_text('base = "quick"\n[task.tank.class_weights]\nsideways = 1.0\n')
    with pytest.raises(ConfigError, match="unknown class.*sideways"):
        load_config(bad)
    bad.write_text('base = "quick"\n[task.tank]\nahead_tasks_share = 1.5\n')
    with pytest.raises(ConfigError, match="ahead_tasks_share must be in"):
        load_config(bad)
    bad.write_text('base = "quick"\n[task]\ndistribution = "anywhere"\n')
    with pytest.raises(ConfigError, match="task.distribution"):
        load_config(bad)
    ok = tmp_path / "ok.toml"
    ok.write_text('base = "quick"\n[task]\ndistribution = "tank"\n[task.tank.class_weights]\nstation = 1.0\n')
    cfg = load_config(ok)
    assert cfg.task.tank.class_weights == {"station": 1.0}        # the table replaces the default
    assert TrainConfig.from_dict(cfg.to_dict()).task.tank == cfg.task.tank


def test_outside_is_the_walls_not_the_margin():
    task = tank_task(size=(2.0, 1.0))
    pos = np.array([[0.99, 0.0], [1.01, 0.0], [0.0, -0.51], [-0.9, 0.45]])
    np.testing.assert_array_equal(tank_tasks.outside(pos, task), [False, True, True, False])
    # the plant frame's start pose maps onto the tank's start pose
    start = np.array([[0.5, -0.2, 1.0]])
    sim0 = np.array([[3.0, 4.0, -0.5]])
    np.testing.assert_allclose(tank_tasks.to_tank(sim0[:, :2], sim0, start), start[:, :2])
    ahead = sim0[:, :2] + 0.1 * np.array([[math.cos(-0.5), math.sin(-0.5)]])
    np.testing.assert_allclose(tank_tasks.to_tank(ahead, sim0, start), start[:, :2] + 0.1 * np.array([[math.cos(1.0), math.sin(1.0)]]))


def test_a_fish_that_swims_into_a_wall_ends_its_episode_on_the_plant():
    from pdfs_train.envs.plant_env import PlantVecEnv

    task = tank_task(size=(1.0, 1.0), margin=0.1, dist_near=0.2, dist_max=0.3, near_min=0.05,
                     class_weights={"ahead": 1.0})
    env = PlantVecEnv(3, task, seed=1)
    env.reset()
    for _ in range(60):
        env.step(np.tile([1.0, 1.0, 0.0], (3, 1)))       # full speed, straight on
        if len(env.episodes) >= 3:
            break
    eps = env.episodes
    assert eps and any(e["left_tank"] for e in eps)
    for e in eps:
        assert e["task_class"] == 0
        if e["left_tank"]:
            assert not e["success"] and e["terminated"]


def test_a_fish_that_swims_into_a_wall_ends_its_episode_on_the_surrogate(random_surrogate):
    import torch

    from pdfs_train.envs.surrogate_env import SurrogateVecEnv

    task = tank_task(size=(1.0, 1.0), margin=0.1, dist_near=0.2, dist_max=0.3, near_min=0.05,
                     class_weights={"station": 1.0})
    env = SurrogateVecEnv(random_surrogate, 8, task, seed=0)
    env.reset_tensor()
    for _ in range(40):                                   # 0.05 m per cycle ahead: out within 28 cycles
        env.step_tensor(torch.zeros(8, 3))
    eps = env.pop_episodes()
    assert eps and all(e["left_tank"] and e["terminated"] and not e["success"] for e in eps)
    assert all(e["length"] <= 28 for e in eps)


def test_obs_v1_expresses_the_whole_tank_within_its_tank_ranges():
    """obs_v1 is kept (contracts.md 5): the first observation of every whole-tank task, by the
    obs_v1 formulas, lies in RANGES_TANK; the calibration fallback and the parity inputs of a
    whole-tank checkpoint are drawn over those ranges."""
    from pdfs_core.spec.obs_v1 import NAMES, RANGES, RANGES_TANK, ranges_for
    from pdfs_train.envs import obs as O
    from pdfs_train.export import calibration

    tk = draw()
    fwd, lat = O.target_body(tk["target_x"], tk["target_y"], np.zeros(len(tk["horizon"])), 0.0, 0.0)
    lo = {r[0]: r[1] for r in RANGES_TANK}
    hi = {r[0]: r[2] for r in RANGES_TANK}
    for name, v in (("tgt_fwd", fwd), ("tgt_lat", lat), ("t_left", tk["horizon"])):
        assert lo[name] <= v.min() and v.max() <= hi[name], name
    assert ranges_for("ahead") is RANGES and ranges_for("tank") is RANGES_TANK
    assert [r[0] for r in RANGES_TANK] == list(NAMES)
    with pytest.raises(ValueError, match="unknown task distribution"):
        ranges_for("pool")
    assert calibration.task_ranges({"distribution": "tank"}) is RANGES_TANK and calibration.task_ranges(None) is RANGES
    obs = calibration.sample_obs_v1(4000, np_rng(0, "t"), RANGES_TANK)
    assert obs[:, 0].min() < -2.5 and obs[:, 5].max() > 25.0


def test_whole_tank_rewards_stay_finite_when_holding_station(random_surrogate):
    """D_0 = 0 for station keeping: the progress and terminal error use max(D_0, d_ref_min)."""
    import torch

    from pdfs_train.envs.surrogate_env import SurrogateVecEnv

    env = SurrogateVecEnv(random_surrogate, 16, tank_task(class_weights={"station": 1.0, "near_slow": 1.0}), seed=2)
    env.reset_tensor()
    g = torch.Generator().manual_seed(0)
    for _ in range(80):
        _, rew, *_ = env.step_tensor(2 * torch.rand(16, 3, generator=g) - 1)
        assert torch.isfinite(rew).all()
    eps = env.pop_episodes()
    assert eps and all(np.isfinite(e["return"]) for e in eps)
    assert any(e["d0"] == 0.0 for e in eps)
