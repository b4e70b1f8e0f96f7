"""Wake memory and the Jones/Wagner lag: a frequency step up and the same step down recover
with measurably different time constants (appendix E.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdfs_plant import CycleRunner, FishPlant, PlantParams
from pdfs_plant.wake import JONES_A, JONES_B, TailForce

A20 = math.radians(20.0)
U_CRUISE = {2.0: 0.29, 4.0: 0.56}  # steady speeds at 20 deg (docs/plant.md table)


def step_response(f0, f1, before=5.0, after=10.0, **kw):
    p = FishPlant(PlantParams(**kw), seed=0)
    p.reset(velocity=(U_CRUISE[f0], 0.0, 0.0))
    run = CycleRunner(p)
    run.cpg.start_steady(f0, A20, 0.0)
    while p.t < before:
        run.run_gait((f0, A20, 0.0))
    t0 = p.t
    t, u, eta = [], [], []
    while p.t < before + after:
        s = run.run_gait((f1, A20, 0.0))
        t.append(p.t - t0)
        u.append(s.mean_u[0])
        eta.append(p.wake_state()["eta"])
    return np.array(t), np.array(u), np.array(eta)


def settle_time(t, u, band=0.02):
    final = u[-4:].mean()
    out = np.flatnonzero(np.abs(u - final) > band * final)
    return (t[out[-1]] if len(out) else 0.0), final


@pytest.fixture(scope="module")
def responses():
    return {
        "up": step_response(2.0, 4.0),
        "down": step_response(4.0, 2.0),
        "down_nomem": step_response(4.0, 2.0, wake_memory=False),
    }


def test_thrust_recovers_fast_after_an_increase_slowly_after_a_decrease(responses):
    t_up, _, eta_up = responses["up"]
    t_dn, _, eta_dn = responses["down"]
    assert eta_up.min() > 0.95  # E.4: mild deflections after an increase
    assert eta_dn.min() < 0.8  # E.4: the old dense wake deflects the new vortices
    rec_up = t_up[np.flatnonzero(eta_up > 0.99)[0]]  # thrust within 1 %
    rec_dn = t_dn[np.flatnonzero(eta_dn > 0.99)[0]]
    assert rec_up < 1.0  # about a cycle at 4 Hz once the CPG's frequency has converged
    assert rec_dn > 3.0 * rec_up, (rec_up, rec_dn)  # several cycles at 2 Hz


def test_speed_settles_measurably_slower_after_a_decrease(responses):
    ts_up, uf_up = settle_time(*responses["up"][:2])
    ts_dn, uf_dn = settle_time(*responses["down"][:2])
    assert uf_up > 1.3 * uf_dn  # the step changes the cruising speed by a third or more
    assert ts_dn > 1.8 * ts_up, (ts_up, ts_dn)
    ts_dn0, _ = settle_time(*responses["down_nomem"][:2])
    assert ts_dn > 1.15 * ts_dn0  # the wake memory's share of the difference


def test_wake_memory_makes_the_speed_undershoot_after_a_decrease(responses):
    _, u, _ = responses["down"]
    _, u0, eta0 = responses["down_nomem"]
    assert np.all(eta0 == 1.0)
    final, final0 = u[-4:].mean(), u0[-4:].mean()
    assert final == pytest.approx(final0, rel=0.02)  # steady state is the same
    assert u.min() < 0.985 * final  # with memory: undershoot and recovery
    assert u0.min() > 0.995 * final0  # without: monotone approach


def test_jones_lag_step_response_is_wagner():
    """A constant edge velocity switched on at t = 0: the lagged thrust follows
    phi(s) = 1 - 0.165 e^(-0.0455 s) - 0.335 e^(-0.3 s), s = U t / b."""
    p = PlantParams(wake_memory=False)
    tf = TailForce(1, p)
    ix = np.zeros(1, dtype=np.int64)
    u, w = 0.3, 0.2  # vx = -u
    speed = math.hypot(u, w)
    fqs = 0.5 * p.fin_added_mass_per_length * w * w
    dt = 0.005
    out = []
    for k in range(1, 401):
        fx, _ = tf.update(ix, np.array([k * dt]), np.array([-u]), np.array([w]))
        out.append(fx[0] / fqs)
    out = np.array(out)
    s = speed * np.arange(1, 401) * dt / p.fin_semichord_m
    phi = 1 - JONES_A[0] * np.exp(-JONES_B[0] * s) - JONES_A[1] * np.exp(-JONES_B[1] * s)
    # the exact discretisation of the two first-order states: equal up to the first sample
    assert np.allclose(out, phi, atol=0.02)
    assert out[0] < 0.6 and out[-1] == pytest.approx(phi[-1], abs=1e-3)


def test_tail_force_measures_the_tail_beat_frequency():
    p = PlantParams()
    a = TailForce(1, p)
    ix = np.zeros(1, dtype=np.int64)
    rng = np.random.default_rng(0)
    for k in range(1, 2000):
        t = k * 0.005
        vx, vy = -0.3 + 0.05 * rng.normal(), 0.4 * math.sin(2 * math.pi * 3 * t)
        fx, fy = a.update(ix, np.array([t]), np.array([vx]), np.array([vy]))
        assert np.isfinite(fx[0]) and np.isfinite(fy[0])
    assert a.f_tail[0] == pytest.approx(3.0, rel=0.02)  # the measured tail-beat frequency
    assert a.eta[0] == pytest.approx(1.0, abs=0.01)  # steady beating: f_w = f, no thrust loss


def _swim_after_rest(rest_s, backend, jitter_rad=0.0):
    """Rest `rest_s` (zero setpoints, plus a tiny jitter if given), then 3 s of a 2 Hz tail beat.
    Returns the displacement from the pose at the end of the rest (every 5 ms) and the wake's eta."""
    p = FishPlant(PlantParams(), seed=0, backend=backend)
    p.reset(seed=0)
    n_rest = int(round(rest_s / 0.005))
    for k in range(n_rest):
        j = jitter_rad * math.sin(0.37 * k)
        p.step((j, -j, j), 5)
    rest_state = p.wake_state()
    x0 = p.pose().copy()
    out, eta = [], []
    for k in range(600):
        ph = 2 * math.pi * 2.0 * k * 0.005
        p.step(tuple(math.radians(20.0) * math.sin(ph - i * math.pi / 3) for i in range(3)), 5)
        out.append(p.pose() - x0)
        eta.append(p.wake_state()["eta"])
    return rest_state, np.array(out), np.array(eta)


@pytest.mark.parametrize("backend", ["python", "c"])
def test_a_start_from_rest_does_not_depend_on_how_long_the_fish_rested(backend):
    # the wake is reset to, and kept at, the state of a fish at rest; the first crossing after
    # rest only starts the clock, so a replay from a reset meets a long-resting fish's state
    short = _swim_after_rest(0.2, backend)
    long = _swim_after_rest(4.3, backend)
    f_rest = 0.5 / PlantParams().wake_max_half_period_s
    for state in (short[0], long[0]):
        assert state == {"f_tail": 0.0, "f_wake": f_rest, "eta": 1.0}
    np.testing.assert_allclose(short[2], long[2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(short[1], long[1], rtol=0, atol=1e-6)
    assert short[1][-1, 0] > 0.3  # it swam


def test_jitter_of_a_resting_tail_is_not_a_tail_beat():
    # crossings of a tiny w (a 1e-6 rad jitter of the setpoints) do not count: no "wake" at rest
    state, _, _ = _swim_after_rest(3.0, "python", jitter_rad=1e-6)
    assert state["f_wake"] == 0.5 / PlantParams().wake_max_half_period_s and state["eta"] == 1.0
