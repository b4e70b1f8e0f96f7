"""cpg_v1 in NumPy: the shared vectors, phase lags, convergence, cycle locking, stop."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from pdfs_plant import Cpg, action_to_gait

VECTORS = "spec/vectors/cpg_v1.json"


def test_vectors_are_fresh(repo_root):
    r = subprocess.run([sys.executable, str(repo_root / "scripts" / "gen_cpg_vectors.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_vectors_replay(repo_root):
    """Replaying each scenario's events reproduces every sample (float64: exactly)."""
    doc = json.loads((repo_root / VECTORS).read_text())
    assert doc["spec"] == "cpg_v1" and doc["tolerance_rad"] == 1e-4
    names = {s["name"] for s in doc["scenarios"]}
    assert {"start_from_rest", "freq_step_up", "freq_step_down", "amp_bias_change", "stop_and_restart"} <= names
    for sc in doc["scenarios"]:
        cpg = Cpg(1)
        events = {}
        for ev in sc["events"]:
            events.setdefault(ev["step"], []).append(ev)
        samples = {s["step"]: s for s in sc["samples"]}
        wraps = []
        for k in range(sc["n_steps"] + 1):
            for ev in events.get(k, []):
                g = [float(v) for v in ev["gait"]] if ev["gait"] else None
                {"queue": lambda: cpg.queue_gait(*g), "apply": lambda: cpg.apply_gait(*g), "stop": cpg.stop}[ev["op"]]()
            if k in samples:
                s = samples[k]
                assert np.allclose(cpg.theta()[0], s["theta"], rtol=0, atol=1e-12), (sc["name"], k)
                assert cpg.x[0, 0] == pytest.approx(s["nu"], abs=1e-12)
                assert np.allclose(cpg.phi[0], s["phi"], atol=1e-12)
            if k < sc["n_steps"] and cpg.step()[0]:
                wraps.append(k + 1)
        assert wraps == sc["wraps"], sc["name"]


def test_converges_to_the_gait_with_pi_over_3_lags():
    cpg = Cpg(2)
    cpg.queue_gait(np.array([2.0, 4.0]), math.radians(20), 0.0)
    th = []
    for k in range(3000):
        cpg.step()
        th.append(cpg.theta())
    th = np.array(th[-1000:])
    assert np.allclose(cpg.x[:, 0], [2.0, 4.0], atol=1e-6)  # nu
    assert np.allclose(cpg.x[:, 1], math.radians(20), atol=1e-6)  # r
    d01 = (cpg.phi[:, 0] - cpg.phi[:, 1]) % (2 * math.pi)
    d12 = (cpg.phi[:, 1] - cpg.phi[:, 2]) % (2 * math.pi)
    assert np.allclose(d01, math.pi / 3, atol=1e-3) and np.allclose(d12, math.pi / 3, atol=1e-3)
    assert np.allclose(th.max(axis=0), math.radians(20), atol=1e-3)


def test_cycle_locking_stop_and_apply():
    cpg = Cpg(1)
    cpg.queue_gait(2.0, math.radians(20))  # at rest: at once
    assert cpg.targets[0, 0] == 2.0 and not cpg.has_queued[0]
    for _ in range(1234):
        cpg.step()
    cpg.queue_gait(4.0, math.radians(20))
    assert cpg.targets[0, 0] == 2.0 and cpg.has_queued[0]
    k = 0
    while not cpg.step()[0]:
        assert cpg.targets[0, 0] == 2.0
        k += 1
    assert cpg.targets[0, 0] == 4.0 and k < 500  # applied on the wrap step
    cpg.stop()
    assert cpg.targets[0, 1] == 0.0 and cpg.targets[0, 0] == 4.0 and cpg.stopping[0]
    for _ in range(700):
        cpg.step()
    assert abs(cpg.x[0, 1]) < 1e-3 and cpg.at_rest()[0]  # a_stop = 40: r ~2 % at 0.3 s, at rest (|rdot| < 1e-3) by 0.7 s
    cpg.apply_gait(9.0, 1.0, -1.0)  # clamped into act_v1
    assert np.allclose(cpg.targets[0], [5.0, math.radians(30), math.radians(-10)])
    assert not cpg.stopping[0]


def test_masked_step_and_action_mapping():
    cpg = Cpg(3)
    cpg.apply_action(np.array([[-1, -1, -1], [0, 0, 0], [1, 1, 2]]))
    assert np.allclose(cpg.targets, [[1.0, math.radians(10), math.radians(-10)],
                                     [3.0, math.radians(20), 0.0],
                                     [5.0, math.radians(30), math.radians(10)]])
    assert np.allclose(action_to_gait([0.5, -0.5, 0.25]), [4.0, math.radians(15), math.radians(2.5)])
    before = cpg.phi.copy()
    cpg.step(np.array([True, False, True]))
    assert np.array_equal(cpg.phi[1], before[1]) and not np.array_equal(cpg.phi[0], before[0])
    one = Cpg(1)
    one.apply_action(np.array([[1, 1, 2]]))
    one.step()
    assert np.array_equal(one.phi[0], cpg.phi[2])
