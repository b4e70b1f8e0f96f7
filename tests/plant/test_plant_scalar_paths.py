"""The one-fish scalar read-outs (the emulator's per-chunk path) equal the array ones bitwise."""

from __future__ import annotations

import math

import numpy as np

from pdfs_plant import FishPlant, PlantParams
from pdfs_plant.power import PowerModel


def test_pose_wraps_yaw_as_the_array_path_does():
    p = FishPlant(seed=0)
    rng = np.random.default_rng(0)
    yaws = np.concatenate([rng.uniform(-40.0, 40.0, 2000), np.arange(-12, 13) * math.pi,
                           np.nextafter(np.arange(-12, 13) * math.pi, 0.0), [0.0, -0.0, 1e-300, -1e-300]])
    for yaw in yaws:
        p._e.state[0, 3] = yaw
        assert np.array_equal(p.pose(), p._e.pose()[0]), yaw
    assert -math.pi < p.pose()[2] <= math.pi


def test_bus_one_is_bus_in_floats():
    for params in (PlantParams(), PlantParams(battery_r_ohm=0.0)):
        pm = PowerModel(params)
        for w in np.linspace(0.0, 170.0, 500):
            v, i = pm.bus(np.array(w))
            assert pm.bus_one(float(w)) == (float(v), float(i))


def test_imu_truth_and_time_of_one_fish_equal_the_engine_arrays():
    p = FishPlant(flow="lateral=0.2", seed=1)
    for k in range(50):
        p.step((0.3 * math.sin(k / 5), 0.0, -0.2), 5)
        sf, w = p.imu_truth()
        esf, ew = p._e.imu_truth()
        assert np.array_equal(sf, esf[0]) and np.array_equal(w, ew[0])
        assert p.t == float(p._e.t()[0])
