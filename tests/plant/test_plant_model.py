"""The MuJoCo fish: model constants, head-first swimming, drift to rest, energy, IMU truth,
speed rising with f*A, determinism, FishPlant == PlantBatch."""

from __future__ import annotations

import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from pdfs_plant import FishPlant, PlantBatch, load_model
from pdfs_plant.params import MJCF_PATH


def test_model_constants_come_from_params(params):
    spec = mujoco.MjSpec.from_file(str(MJCF_PATH))
    masses = [spec.body(b).mass for b in ("head", "link1", "link2", "link3")]
    assert sum(masses) == pytest.approx(1.4839, abs=1e-9)  # paper: 1483.9 g
    m = load_model(params)
    assert m.opt.timestep == pytest.approx(0.001)
    assert m.opt.gravity.tolist() == [0.0, 0.0, 0.0]  # neutrally buoyant
    assert np.allclose(m.actuator_forcerange, [[-1.96, 1.96]] * 3)
    assert np.allclose(m.actuator_gainprm[:, 0], params.servo_kp_nm_rad)
    dofs = [m.joint(j).dofadr[0] for j in ("j1", "j2", "j3")]
    assert np.allclose(m.dof_damping[dofs], params.servo_damping)
    # the XML's defaults are PlantParams' defaults (params.py is the one source, the XML
    # documents them)
    raw = mujoco.MjModel.from_xml_path(str(MJCF_PATH))
    assert raw.actuator_forcerange[0, 1] == pytest.approx(params.servo_stall_torque_nm)
    assert raw.actuator_gainprm[0, 0] == pytest.approx(params.servo_kp_nm_rad)
    assert raw.dof_armature[dofs[0]] == pytest.approx(params.servo_armature_kgm2)
    # total length nose to trailing edge 25 cm
    nose = spec.geom("head").size[0]
    chain = -(spec.body("link1").pos[0] + spec.body("link2").pos[0] + spec.body("link3").pos[0] + spec.site("te").pos[0])
    assert nose + chain == pytest.approx(0.25)


def test_xml_damping_is_the_servo_back_emf(params):
    raw = mujoco.MjModel.from_xml_path(str(MJCF_PATH))
    assert raw.dof_damping[raw.joint("j1").dofadr[0]] == pytest.approx(params.servo_damping, rel=1e-3)


def test_swims_head_first_with_the_wave_head_to_tail(drive_fn):
    p = FishPlant(seed=0)
    q = []
    drive_fn(p, 3.0, 20.0, 3.0, steady=False, record=lambda pl: q.append(pl.joint_angles()))
    x, y, yaw = p.pose()
    assert x > 0.4, f"should swim forward (+x, head first), got x = {x:.3f} m"
    assert abs(y) < 0.15 and abs(yaw) < 0.6
    # the body wave travels head to tail: each joint lags the one ahead of it (by ~pi/3)
    q = np.array(q[-200:])  # last second, 5 ms frames
    z = np.exp(-2j * math.pi * 3.0 * np.arange(len(q)) * 0.005)
    ph = np.angle((q * z[:, None]).sum(axis=0))
    lag01 = (ph[0] - ph[1]) % (2 * math.pi)
    lag12 = (ph[1] - ph[2]) % (2 * math.pi)
    assert 0.6 < lag01 < 1.6 and 0.6 < lag12 < 1.6, (lag01, lag12)


def test_zero_gait_drifts_to_rest():
    """Setpoints 0 (servos holding straight): the fish coasts to rest. Quadratic drag makes
    the coast slow (u = u0 / (1 + t / tau) at the end, tau = m / (k u0): a heavy, streamlined
    body; docs/plant.md, "Coasting"): lateral and yaw motion die within seconds, the forward
    speed halves within 10 s, falls below 10 % of its start within 90 s, and a fish at rest
    stays there."""
    p = FishPlant(seed=0)
    p.reset(velocity=(0.3, 0.05, 0.5))
    us = []
    for _ in range(18):
        p.step(np.zeros(3), 5000)
        us.append(p.velocity_body())
    us = np.array(us)
    assert np.all(np.diff(us[:, 0]) < 0) and np.all(us[:, 0] > 0)
    assert us[1, 0] < 0.5 * 0.3
    assert us[-1, 0] < 0.1 * 0.3
    # the hyperbolic law of quadratic drag: 1/u grows linearly in t (within 25 % once the
    # speed is low enough that the bow wave is gone)
    inv = 1.0 / us[3:, 0]
    slope = np.diff(inv)
    assert slope.max() < 1.25 * slope.min(), slope
    assert np.all(np.abs(us[:, 1:]) < 1e-3)
    q = FishPlant(seed=0)
    q.step(np.zeros(3), 3000)
    assert np.hypot(*q.pose()[:2]) < 1e-9 and np.allclose(q.velocity_body(), 0, atol=1e-9)
    assert q.power_w() == pytest.approx(q.params.electronics_idle_w + 3 * 6.0 * 0.008 / 0.85, rel=1e-3)


def test_energy_never_negative_and_never_decreasing(drive_fn):
    p = FishPlant(seed=0)
    e = []
    pw = []
    drive_fn(p, 5.0, 30.0, 2.0, steady=False, record=lambda pl: (e.append(pl.energy_j), pw.append(pl.power_w())))
    e = np.array(e)
    assert e[0] >= 0 and np.all(np.diff(e) > 0)
    assert min(pw) >= p.params.electronics_idle_w
    # bus voltage and current are consistent with the power
    assert p.bus_voltage_v() * p.current_a() == pytest.approx(p.power_w(), rel=1e-9)
    assert p.bus_voltage_v() < p.params.battery_ocv_v
    # braking against the water never feeds energy back: power stays above idle even in a stop
    p.step(np.zeros(3), 200)
    assert p.power_w() >= p.params.electronics_idle_w


def test_speed_rises_with_f_and_a_where_the_servos_follow(cruise_fn):
    u_f = [cruise_fn(f, 10.0, seconds=3.0) for f in (1.0, 2.0, 3.0)]
    u_a = [cruise_fn(2.0, a, seconds=3.0) for a in (10.0, 20.0, 30.0)]
    assert u_f[0] < u_f[1] < u_f[2], u_f
    assert u_a[0] < u_a[1] < u_a[2], u_a
    assert 0.03 < u_f[0] and u_a[2] < 0.6


def test_servo_limits_cap_the_amplitude(drive_fn):
    """At 5 Hz and 30 deg the commanded joint speed (16 rad/s) exceeds the servo's no-load
    speed (7 rad/s): the reached amplitude falls well short; at 1 Hz it is reached."""
    reached = {}
    for f in (1.0, 5.0):
        p = FishPlant(seed=0)
        q = []
        drive_fn(p, f, 30.0, 2.0, record=lambda pl: q.append(pl.joint_angles()))
        reached[f] = np.degrees(np.ptp(np.array(q[-200:]), axis=0) / 2).mean()
    assert reached[1.0] == pytest.approx(30.0, abs=1.5)
    assert reached[5.0] < 24.0


def test_imu_truth_at_rest_and_turning():
    p = FishPlant(seed=0)
    p.step(np.zeros(3), 10)
    sf, w = p.imu_truth()
    assert np.allclose(sf, [0, 0, 9.80665], atol=1e-6) and np.allclose(w, 0, atol=1e-9)
    p.reset(velocity=(0.0, 0.0, 0.4))
    p.step(np.zeros(3), 5)
    sf, w = p.imu_truth()
    assert w[2] == pytest.approx(p.velocity_body()[2], rel=0.05)


def test_pose_api_and_start_pose():
    p = FishPlant(seed=0)
    p.reset(pose=(1.0, 0.5, 3.0))
    assert np.allclose(p.pose(), (1.0, 0.5, 3.0))
    p.reset(pose=(0.0, 0.0, 4.0))
    assert p.pose()[2] == pytest.approx(4.0 - 2 * math.pi)  # wrapped to (-pi, pi]
    assert p.t == 0.0 and p.energy_j == 0.0
    with pytest.raises(ValueError):
        p.step([0.0, 0.0], 1)
    with pytest.raises(ValueError):
        p.step([0.0, float("nan"), 0.0], 1)
    with pytest.raises(ValueError):
        p.step([0.0, 0.0, 0.0], -1)


def _run(p, chunks):
    rng = np.random.default_rng(5)
    for k in chunks:
        p.step(rng.uniform(-0.5, 0.5, 3), k)
    return p


def test_determinism_same_seed_same_trajectory():
    flow = "lateral=0.2,gust=0.2,jet=0.5:1,inflow=0.05"
    a = _run(FishPlant(seed=7, flow=flow), [5] * 300)
    b = _run(FishPlant(seed=7, flow=flow), [5] * 300)
    assert np.array_equal(a.pose(), b.pose()) and a.energy_j == b.energy_j
    c = _run(FishPlant(seed=8, flow=flow), [5] * 300)
    assert not np.array_equal(a.pose(), c.pose())
    # reset(seed) repeats the run exactly
    a.reset(seed=7)
    _run(a, [5] * 300)
    assert np.array_equal(a.pose(), b.pose())


def test_chunking_does_not_change_the_trajectory():
    """The tail force is updated on a fixed grid of the plant's own steps, so the same
    setpoints held for 1+4 steps or 5 give the same trajectory."""
    a = FishPlant(seed=1)
    b = FishPlant(seed=1)
    sp = np.radians([10.0, -5.0, 20.0])
    for _ in range(100):
        a.step(sp, 5)
        b.step(sp, 1)
        b.step(sp, 3)
        b.step(sp, 1)
    assert np.array_equal(a.pose(), b.pose())
    assert a.energy_j == pytest.approx(b.energy_j, rel=1e-12)


def test_fish_plant_equals_plant_batch(drive_fn):
    flow = "lateral=0.3:0.04,inflow=0.03"
    p = FishPlant(seed=3, flow=flow)
    b = PlantBatch(3, seed=3, flow=flow)
    drive_fn(p, 2.0, 20.0, 1.0)
    drive_fn(b, 2.0, 20.0, 1.0)
    # fish i of a batch draws from child i of SeedSequence(3); FishPlant(seed=3) is child 0
    assert np.allclose(p.pose(), b.pose()[0], rtol=0, atol=1e-9)
    assert p.energy_j == pytest.approx(b.energy_j[0], rel=1e-9)
    assert not np.allclose(b.pose()[0], b.pose()[1])  # different flow realisations


def test_batch_fish_are_independent_and_subsets_step_alone():
    b = PlantBatch(3, seed=0)
    sp = np.radians([[10, 0, 0], [0, 20, 0], [0, 0, 30]])
    b.step(sp, 50)
    singles = []
    for i in range(3):
        q = PlantBatch(1, seed=0)
        q.step(sp[i], 50)
        singles.append(q.joint_angles()[0])
    assert np.allclose(b.joint_angles(), np.array(singles), atol=1e-12)
    b.step(sp[1:2], 20, idx=[1])
    assert b.steps.tolist() == [50, 70, 50]
    assert b.t[1] == pytest.approx(0.07)


def test_no_torch_in_the_plant():
    code = ("import sys; import pdfs_plant, pdfs_plant.sweep; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={"PYTHONPATH": ":".join(sys.path)})
    assert r.returncode == 0, r.stderr


def test_batch_reset_of_some_fish_leaves_the_others_and_repeats_their_episodes():
    """reset(idx=...) restarts only those fish, each with its next flow realisation: fish 1's
    second episode is the same whether the whole batch or fish 1 alone was reset."""
    flow = "inflow=0.05,gust=0.2:0.3,lateral=0.2"
    sp = np.radians([[15, -5, 20], [10, 10, -10], [0, 20, 5]])

    def run(b, steps=400):
        for _ in range(steps // 5):
            b.step(sp, 5)

    a = PlantBatch(3, seed=5, flow=flow)
    ref = PlantBatch(3, seed=5, flow=flow)
    run(a)
    run(ref)
    a.reset(idx=[1], pose=(0.1, 0.2, 0.3))
    ref_all = PlantBatch(3, seed=5, flow=flow)
    run(ref_all)
    ref_all.reset(pose=(0.1, 0.2, 0.3))
    assert a.steps.tolist() == [400, 0, 400]
    assert np.allclose(a.pose()[1], (0.1, 0.2, 0.3)) and a.energy_j[1] == 0.0
    run(a)
    run(ref)
    run(ref_all)
    assert np.array_equal(a.pose()[[0, 2]], ref.pose()[[0, 2]])  # untouched fish go on as before
    assert np.allclose(a.pose()[1], ref_all.pose()[1], rtol=0, atol=1e-12)  # same 2nd episode
    with pytest.raises(ValueError, match="without idx"):
        a.reset(seed=1, idx=[0])
    with pytest.raises(ValueError, match="fish numbers"):
        a.reset(idx=[3])
