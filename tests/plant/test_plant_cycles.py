"""CycleRunner: cycle-locked control on PlantBatch or FishPlants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdfs_plant import CycleRunner, FishPlant, PlantBatch


def test_each_fish_runs_exactly_one_of_its_own_cycles():
    acts = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.5]])  # 1, 3, 5 Hz
    run = CycleRunner(PlantBatch(3, seed=1))
    first = run.run_cycle(acts)
    assert first.complete.all()
    stats = [run.run_cycle(acts) for _ in range(4)]
    last = stats[-1]
    assert np.allclose(last.duration_s, [1.0, 1 / 3, 0.2], atol=0.0011)
    assert np.allclose(last.gait[:, 0], [1.0, 3.0, 5.0])
    # consecutive cycles tile each fish's own time line
    for a, b in zip(stats, stats[1:]):
        assert np.allclose(b.t_start, a.t_wrap)
    assert np.allclose(last.energy_j, last.mean_power_w * last.duration_s)
    assert np.all(last.mean_power_w > 1.0) and np.all(last.mean_u > 0.05)
    assert np.allclose(last.mean_r, last.mean_imu_yaw_rate)
    d = last.end_pose[:, :2] - last.start_pose[:, :2]
    assert np.allclose(np.hypot(*last.displacement_body.T), np.hypot(*d.T))
    assert last.max_track_err_rad[2] > last.max_track_err_rad[0]  # the servo lags most at 5 Hz 30 deg


def test_batch_and_list_of_fish_agree():
    acts = np.array([[0.0, 0.5, 0.0], [0.5, -0.5, 0.2]])
    rb = CycleRunner(PlantBatch(2, seed=4))
    fish = [FishPlant(seed=4), FishPlant(seed=4)]
    rl = CycleRunner(fish)
    for _ in range(3):
        sb = rb.run_cycle(acts)
        sl = rl.run_cycle(acts)
    assert np.allclose(sb.duration_s, sl.duration_s, atol=1e-12)
    # fish 0 of the batch is FishPlant(seed=4) (still water: the seed does not matter here)
    assert np.allclose(sb.end_pose, sl.end_pose, atol=1e-9)
    assert np.allclose(sb.energy_j, sl.energy_j, rtol=1e-9)


def test_rejects_bad_shapes():
    run = CycleRunner(FishPlant(seed=0))
    with pytest.raises(ValueError):
        run.run_cycle(np.zeros(3))
    with pytest.raises(ValueError):
        CycleRunner(FishPlant(seed=0), servo_rate_hz=300.0)  # not a divisor of 1 kHz
    with pytest.raises(TypeError):
        CycleRunner([1, 2])


def test_decision_at_the_wrap_applies_at_once():
    """contracts.md 4: the decision made at wrap k is applied at wrap k (the same step)."""
    run = CycleRunner(FishPlant(seed=0))
    run.run_gait((2.0, math.radians(20), 0.0))
    s = run.run_gait((4.0, math.radians(20), 0.0))
    assert s.gait[0, 0] == 4.0
    assert s.duration_s[0] < 0.5  # the new (faster) oscillator already governs this cycle
