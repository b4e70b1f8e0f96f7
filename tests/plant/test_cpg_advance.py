"""`Cpg.advance` in C (csrc/cpg_step.c, `ccpg`) against the NumPy step it replaces in the
cycle runner: the same steps taken and wraps, the same state to float rounding (C's sin is the C
library's, NumPy's its own), over long runs with gait changes applied at wraps, queued gaits,
stops and clamped out-of-range gaits, with fish masked in and out."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from pdfs_plant import Cpg
from pdfs_plant import ccpg
from pdfs_plant import engine as plant_engine

STATE_TOL = 1e-9   # rad, rad/s, Hz: the runs below differ by a few 1e-14 at most


def _numpy_advance(cpg: Cpg, mask, limit):
    """The loop plant_runner.run_cycle ran before Cpg.advance: one NumPy step per ms."""
    m = np.array(mask, bool)
    lim = np.broadcast_to(np.asarray(limit, np.int64), (cpg.n,))
    took = np.zeros(cpg.n, np.int64)
    wrapped = np.zeros(cpg.n, bool)
    for _ in range(int(lim.max(initial=0))):
        m &= took < lim
        if not m.any():
            break
        wr = cpg.step(m)
        took[m] += 1
        wrapped[m] = wr[m]
        m &= ~wr
    return took, wrapped


def _state(c: Cpg) -> np.ndarray:
    return np.concatenate([c.x.ravel(), c.xd.ravel(), c.phi.ravel(), c.targets.ravel()])


def _pair(n: int):
    a, b = Cpg(n), Cpg(n)
    b._clib = None                # the NumPy path
    assert a._c_lib() is not None, "the C CPG kernel should build on this machine"
    return a, b


def _drive(seed: int, n: int = 7, chunks: int = 6000):
    """Both CPGs through the same commands; returns the largest state difference seen."""
    rng = np.random.default_rng(seed)
    c, p = _pair(n)
    worst = 0.0
    gait0 = np.column_stack([rng.uniform(1, 5, n), np.radians(rng.uniform(10, 30, n)), np.zeros(n)])
    for cpg in (c, p):
        cpg.queue_gait(gait0[:, 0], gait0[:, 1], gait0[:, 2])
    wraps = 0
    for k in range(chunks):
        mask = rng.uniform(size=n) < 0.9
        limit = rng.integers(0, 8, n)
        t1, w1 = c.advance(mask, limit)
        t2, w2 = _numpy_advance(p, mask, limit)
        assert np.array_equal(t1, t2) and np.array_equal(w1, w2), f"chunk {k}"
        wraps += int(w1.sum())
        worst = max(worst, float(np.max(np.abs(_state(c) - _state(p)))))
        # the runner's decisions: a new gait at a wrap (sometimes out of act_v1's range)
        ix = np.flatnonzero(w1)
        if len(ix):
            g = np.column_stack([rng.uniform(0.5, 6, len(ix)), np.radians(rng.uniform(5, 40, len(ix))),
                                 np.radians(rng.uniform(-15, 15, len(ix)))])
            for cpg in (c, p):
                cpg.apply_gait(g[:, 0], g[:, 1], g[:, 2], idx=ix)
        r = rng.uniform()
        if r < 0.01:                                   # a queued gait mid-cycle
            i = rng.integers(n)
            for cpg in (c, p):
                cpg.queue_gait(2.5, math.radians(15), math.radians(-5), idx=[i])
        elif r < 0.015:                                # a stop (a_stop on r and b), then a restart
            i = rng.integers(n)
            for cpg in (c, p):
                cpg.stop(idx=[i])
        elif r < 0.02:
            i = rng.integers(n)
            for cpg in (c, p):
                cpg.queue_gait(float("nan"), float("nan"), float("nan"), idx=[i])
    assert np.array_equal(c.has_queued, p.has_queued) and np.array_equal(c.stopping, p.stopping)
    return worst, wraps


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_c_advance_equals_the_numpy_steps(seed):
    worst, wraps = _drive(seed)
    assert wraps > 100                                  # the commands above were exercised
    assert worst < STATE_TOL


def test_limits_and_masks():
    c, p = _pair(3)
    for cpg in (c, p):
        cpg.queue_gait(5.0, math.radians(30), 0.0)
    t, w = c.advance([True, False, True], [0, 9, 4])
    assert t.tolist() == [0, 0, 4] and not w.any()
    t, w = c.advance(True, 10_000)                     # every fish runs to its wrap
    assert w.all() and (t > 0).all() and (t < 10_000).all()
    assert c.wrapped.tolist() == [True, True, True]


def test_numpy_path_when_the_plant_runs_python(monkeypatch):
    monkeypatch.setenv("PDFS_PLANT_BACKEND", "python")
    assert Cpg(2)._c_lib() is None


def test_no_compiler_steps_in_numpy_with_a_warning(monkeypatch, tmp_path, caplog):
    monkeypatch.setattr(ccpg, "_lib", None)
    monkeypatch.setattr(plant_engine, "resolve_backend", lambda b: "c")
    monkeypatch.setenv("PDFS_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    cpg = Cpg(2)
    with caplog.at_level("WARNING"):
        assert cpg._c_lib() is None
    assert "C CPG kernel unavailable" in caplog.text
    cpg.queue_gait(2.0, math.radians(20), 0.0)
    took, _ = cpg.advance(True, 5)
    assert took.tolist() == [5, 5]


def test_a_cpg_with_its_kernel_pickles():
    c = Cpg(2)
    c.queue_gait(3.0, math.radians(20), 0.0)
    c.advance(True, 50)
    d = pickle.loads(pickle.dumps(c))
    assert np.array_equal(_state(c), _state(d))
    assert np.array_equal(c.advance(True, 300)[0], d.advance(True, 300)[0])
