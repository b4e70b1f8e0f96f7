"""The masked use of the plant's cpg_v1 (contracts.md 3) that training relies on, and the cycle
runner's timing."""

import math

import numpy as np

from pdfs_train.envs.plant_runner import CycleSim
from pdfs_plant import Cpg


def test_cpg_phase_lags_convergence_and_masked_steps():
    c = Cpg(2)
    c.apply_action(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.5]]), np.arange(2))
    m = np.array([True, True])
    wraps = np.zeros(2, int)
    for _ in range(3000):
        wraps += c.step(m)
    # 3 s at 3 Hz and at 5 Hz (after the ~0.6 s convergence of nu)
    assert abs(c.x[0, 0] - 3.0) < 1e-3 and abs(c.x[1, 0] - 5.0) < 1e-3
    assert abs(c.x[1, 1] - math.radians(30)) < 1e-3 and abs(c.x[1, 2] - math.radians(5)) < 1e-3
    assert 7 <= wraps[0] <= 9 and 12 <= wraps[1] <= 15
    lag = (c.phi[:, :-1] - c.phi[:, 1:]) % (2 * math.pi)
    assert np.allclose(lag, math.pi / 3, atol=1e-3)          # each joint lags the one ahead by pi/3
    before = c.phi.copy()
    c.step(np.array([True, False]))
    assert np.array_equal(c.phi[1], before[1]) and not np.array_equal(c.phi[0], before[0])
    c.stop(np.arange(2))
    for _ in range(600):
        c.step(m)
    assert c.at_rest().all()


def test_cycle_ends_at_the_wrap_and_fish_swim_forward():
    sim = CycleSim(2, seed=0)
    sim.reset()
    a = np.array([[0.0, 0.5, 0.0], [1.0, 0.5, 0.0]])
    for _ in range(15):
        r = sim.run_cycle(a)
    assert abs(r.duration[0] - 1 / 3) < 0.01 and abs(r.duration[1] - 0.2) < 0.01
    assert (r.u_mean > 0.05).all() and (r.end_pose[:, 0] > 0.3).all()     # head first
    assert r.u_mean[1] > r.u_mean[0]                                          # faster at 5 Hz
    assert (r.p_mean > 0).all() and np.allclose(r.energy_j, r.p_mean * r.duration)


def test_cycle_sim_drives_the_plants_cpg_to_each_fishs_own_wrap():
    """Fish at different frequencies finish their cycles at different steps: each oscillator
    stops exactly at its own lead wrap (phase 0) and waits there."""
    sim = CycleSim(3, seed=1)
    sim.reset()
    a = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    for _ in range(4):
        sim.run_cycle(a)
    assert isinstance(sim.cpg, Cpg)
    assert np.all(sim.cpg.phi[:, 0] < 2 * math.pi * 0.006)  # within one 1 ms step of the wrap
    assert np.all(sim.cpg.phi[:, 0] >= 0.0)
