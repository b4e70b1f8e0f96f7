"""Power model, IMU model and tracker model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdfs_plant import ImuModel, PlantParams, Tracker
from pdfs_plant.power import PowerModel
from pdfs_plant.sensors import G


def test_power_model_physics():
    p = PlantParams()
    pm = PowerModel(p)
    zero = np.zeros((1, 3))
    idle = pm.total_power(zero, zero)[0]
    assert idle == pytest.approx(p.electronics_idle_w + 3 * p.servo_voltage_v * p.servo_idle_current_a / p.bec_efficiency)
    # one servo stalled at full torque: copper loss = stall torque x no-load speed = V I_stall
    stall = pm.total_power(np.array([[p.servo_stall_torque_nm, 0, 0]]), zero)[0] - idle
    assert stall * p.bec_efficiency == pytest.approx(p.servo_stall_torque_nm * p.servo_no_load_speed_rad_s)
    # at no-load speed with the commanded torque all spent on back-EMF: only friction
    w = p.servo_no_load_speed_rad_s
    nl = pm.total_power(np.array([[p.servo_stall_torque_nm, 0, 0]]), np.array([[w, 0, 0]]))[0] - idle
    assert nl * p.bec_efficiency == pytest.approx(p.servo_voltage_v * p.servo_no_load_current_a)
    # back-driven (negative mechanical power): never below idle
    rng = np.random.default_rng(0)
    f = rng.uniform(-2, 2, (1000, 3))
    om = rng.uniform(-10, 10, (1000, 3))
    assert pm.total_power(f, om).min() >= idle
    # battery: V I = P, V below the open-circuit voltage
    v, i = pm.bus(np.array([2.0, 10.0]))
    assert np.allclose(v * i, [2.0, 10.0]) and np.all(v < p.battery_ocv_v)


def test_imu_noise_and_bias_are_mpu6050_like():
    imu = ImuModel(seed=0)
    n = 4000
    sf = np.zeros((n, 3))
    sf[:, 2] = G
    out_a, out_g = [], []
    for k in range(n):
        a, g = imu.measure(sf[k], np.zeros(3))
        out_a.append(a)
        out_g.append(g)
    out_a, out_g = np.array(out_a), np.array(out_g)
    # white noise: 400 ug/sqrt(Hz) and 0.005 deg/s/sqrt(Hz) over ~69 Hz equivalent bandwidth
    sa = 400e-6 * G * math.sqrt(44 * math.pi / 2)
    sg = math.radians(0.005) * math.sqrt(44 * math.pi / 2)
    assert np.diff(out_a, axis=0).std(axis=0) / math.sqrt(2) == pytest.approx(np.full(3, sa), rel=0.1)
    assert np.diff(out_g, axis=0).std(axis=0) / math.sqrt(2) == pytest.approx(np.full(3, sg), rel=0.1)
    # the mean is truth + a per-part bias of the datasheet's order
    bias_a = out_a.mean(axis=0) - [0, 0, G]
    assert np.all(np.abs(bias_a) < 0.1 * G) and np.abs(bias_a).max() > 1e-4
    assert np.all(np.abs(out_g.mean(axis=0)) < math.radians(5))
    # seeded: same seed, same samples; another seed, another part
    a1 = ImuModel(seed=3).measure(sf[0], np.zeros(3))
    a2 = ImuModel(seed=3).measure(sf[0], np.zeros(3))
    a3 = ImuModel(seed=4).measure(sf[0], np.zeros(3))
    assert np.array_equal(a1[0], a2[0]) and not np.array_equal(a1[0], a3[0])
    # full-scale saturation (+-2 g, +-250 deg/s)
    a, g = imu.measure(np.array([50.0, 0, 0]), np.array([0, 0, 10.0]))
    assert a[0] == pytest.approx(2 * G) and g[2] == pytest.approx(math.radians(250))
    # batched: one bias per fish
    imu4 = ImuModel(seed=1, n=4)
    a, g = imu4.measure(np.tile([0, 0, G], (4, 1)), np.zeros((4, 3)))
    assert a.shape == (4, 3) and len(set(np.round(a[:, 0], 9))) == 4


def test_tracker_rate_latency_noise_dropouts():
    trk = Tracker(rate_hz=50, noise_m=0.002, noise_yaw=0.01, latency_s=0.03, dropout=0.1, seed=0)
    fixes = []
    dt = 0.002
    got_at = []
    for k in range(int(20 / dt) + 1):
        t = k * dt
        pose = (0.1 * t, 0.05, 3.135)
        for fx in trk.update(t, pose):
            fixes.append(fx)
            got_at.append(t)
    fixes = np.array(fixes)
    n_frames = 20 * 50 + 1
    assert trk.frames == pytest.approx(n_frames, abs=1)
    assert trk.dropped + len(fixes) == pytest.approx(trk.frames, abs=2)  # the last ones still pending
    assert 0.05 < trk.dropped / trk.frames < 0.15
    lat = np.array(got_at) - fixes[:, 0]
    assert lat.min() >= 0.03 - 1e-9 and lat.max() < 0.03 + dt + 1e-9
    err_x = fixes[:, 1] - 0.1 * fixes[:, 0]
    assert err_x.std() == pytest.approx(0.002, rel=0.15)
    # yaw wrapped to (-pi, pi]: 3.135 + noise crosses pi often
    assert np.all(fixes[:, 3] <= math.pi) and np.all(fixes[:, 3] > -math.pi) and (fixes[:, 3] < 0).any()
    # a slow caller gets one fix per call
    slow = Tracker(rate_hz=50, latency_s=0.0, dropout=0.0, seed=1)
    assert len(slow.update(0.0, (0, 0, 0))) == 1 and len(slow.update(1.0, (0, 0, 0))) == 1
    with pytest.raises(ValueError):
        Tracker(dropout=1.0)


def test_tracker_skipped_until_next_due_gives_the_same_fixes():
    """A caller that skips update() while t + 1e-12 < next_due_t() (the emulator, per chunk)
    gets the same fixes, the same draws and the same counts as one that calls it every step."""
    def fixes(skip):
        tr = Tracker(rate_hz=50.0, latency_s=0.03, dropout=0.2, seed=5)
        out, calls = [], 0
        for k in range(4000):
            t = k * 0.005
            if skip and t + 1e-12 < tr.next_due_t():
                continue
            calls += 1
            out.extend(tr.update(t, (0.001 * k, -0.002 * k, 0.01 * k)))
        return out, (tr.frames, tr.dropped), calls

    every, skipped = fixes(False), fixes(True)
    assert every[:2] == skipped[:2] and len(every[0]) > 700 and every[1][1] > 0
    assert skipped[2] < every[2] / 2          # it did skip


def test_tracker_dropout_draw_is_uniforms():
    """The tracker draws its dropout with Generator.random(), which is uniform()'s draw
    (0 + 1 * u from the same 64 bits), interleaved with the normals as before."""
    for seed in range(20):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        for _ in range(200):
            assert a.normal(0.0, 1.0, 3).tolist() == b.normal(0.0, 1.0, 3).tolist()
            assert a.uniform() == b.random()
