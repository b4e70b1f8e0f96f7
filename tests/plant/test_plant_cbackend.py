"""The C plant engine (csrc/plant_step.c) against the Python engine, its oracle (model.py).

Every quantity the plant reports is compared over long rollouts (20 s of a gait that steps
its frequency down and up, in uneven chunks) in still water and under each flow kind.

Tolerance: |c - python| <= 1e-9 x the quantity's largest magnitude over the run (+1e-15).
Both engines do the same IEEE double operations in the same order; they may differ only where a
transcendental function comes from a different implementation (the C library's sin / cos / exp
/ pow in the kernel, NumPy's SIMD ones in the flow field on CPUs where NumPy has them). Such a
difference is one ulp; measured here, a one-ulp change of the wave-maker's phase grows to at most
1.3e-13 of any quantity's scale over this 20 s rollout, so 1e-9 leaves a margin of ~10^4 and
still fails on any change of the model (a changed term moves the trajectory by 1e-4 or more).
On this project's CI machines the two engines agree bitwise.
"""

from __future__ import annotations

import numpy as np
import pytest

from pdfs_plant import FishPlant, PlantBatch, cstep
from pdfs_plant import engine as plant_engine

pytestmark = pytest.mark.skipif(plant_engine.resolve_backend(None) != "c", reason="the C plant kernel does not build here")

FLOWS = {
    "still": None,
    "inflow": "inflow=0.08",
    "lateral": "lateral=0.25:0.06",
    "gust": "inflow=0.06,gust=0.2:0.3",
    "jet": "jet=4:3:0.15",
    "plume": "jet=2:6:0.2:0.4:0.3",
    "mixed": "lateral=0.2,gust=0.2:0.5,jet=3:1.5,inflow=0.05",
}
RTOL = 1e-9
CHUNKS = [5, 2, 7, 1, 3, 5, 4]  # uneven chunks: the force grid is the plant's own step count


def _gait(t: float, n: int = 1) -> np.ndarray:
    f = 3.0 if t < 7.0 else (1.5 if t < 14.0 else 4.0)  # down, then up: both wake-memory branches
    ph = np.array([0.0, -np.pi / 3, -2 * np.pi / 3])
    bias = np.radians(5.0) * np.sin(0.4 * t)  # some turning, so yaw and y move too
    amp = np.radians(np.linspace(15.0, 25.0, n))[:, None]
    return amp * np.sin(2 * np.pi * f * t + ph) + bias


def _one_fish_outputs(p: FishPlant) -> np.ndarray:
    sf, w = p.imu_truth()
    ws = p.wake_state()
    return np.concatenate([
        [p.t, p.steps, p.energy_j, p.power_w(), p.bus_voltage_v(), p.current_a()],
        p.pose(), p.velocity_body(), p.joint_angles(), p.joint_velocities(), p.setpoints(), sf, w,
        p.medium_velocity(), p.trailing_edge(), p.tail_force(), [ws["f_tail"], ws["f_wake"], ws["eta"]],
    ])


def _batch_outputs(b: PlantBatch) -> np.ndarray:
    sf, w = b.imu_truth()
    return np.concatenate([
        np.stack([b.t, b.steps, b.energy_j, b.power_w(), b.bus_voltage_v(), b.current_a()], axis=1),
        b.pose(), b.velocity_body(), b.joint_angles(), b.joint_velocities(), b.setpoints(), sf, w,
        b.medium_velocity(), b.trailing_edge(), b.tail_force(),
    ], axis=1)


def _rollout_one(backend: str, flow, seconds: float = 20.0) -> np.ndarray:
    p = FishPlant(flow=flow, seed=7, backend=backend)
    assert p.backend == backend
    p.reset(velocity=(0.2, 0.0, 0.0))
    out = []
    k = 0
    while p.steps < seconds * 1000:
        p.step(_gait(p.t)[0], CHUNKS[k % len(CHUNKS)])
        out.append(_one_fish_outputs(p))
        k += 1
        if k == 1500:  # a reset mid-run: the next flow realisation of the same stream
            p.reset(velocity=(0.1, 0.0, 0.1))
    return np.array(out)


def _assert_close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    scale = np.abs(a).reshape(-1, a.shape[-1]).max(axis=0)
    err = np.abs(a - b).reshape(-1, a.shape[-1]).max(axis=0)
    bad = err > RTOL * scale + 1e-15
    assert not bad.any(), f"columns {np.flatnonzero(bad)}: error {err[bad]} vs scale {scale[bad]}"


@pytest.mark.parametrize("kind", [k if k in ("still", "mixed") else pytest.param(k, marks=pytest.mark.slow)
                                  for k in FLOWS])
def test_one_fish_c_equals_python_over_a_long_rollout(kind):
    py = _rollout_one("python", FLOWS[kind])
    c = _rollout_one("c", FLOWS[kind])
    _assert_close(py, c)
    # the rollout is a real one: the fish swims, the wake memory acts, the flow is felt
    assert py[:, 9].max() > 0.15 and py[:, 36].min() < 0.99
    if kind != "still":
        assert np.abs(py[:, 27:29]).max() > 0.01


def _rollout_batch(backend: str, nthread: int | None = None, seconds: float = 5.0) -> np.ndarray:
    flows = [FLOWS[k] or "" for k in FLOWS]
    b = PlantBatch(9, flow=flows, seed=11, nthread=nthread, backend=backend)
    b.reset(velocity=(0.15, 0.0, 0.0))
    out = []
    k = 0
    while b.t.max() < seconds:
        ns = 5 if k % 3 else np.array([1, 2, 3, 4, 5, 6, 7, 8, 9])  # fish at different times
        b.step(_gait(float(b.t[0]), b.n), ns)
        if k == 400:
            b.reset(idx=[1, 4, 8], velocity=(0.2, 0.0, 0.0))
        if k == 600:
            b.step(_gait(float(b.t[2]), 2), 3, idx=[2, 5])
        out.append(_batch_outputs(b))
        k += 1
    return np.array(out)


def test_batch_c_equals_python_with_per_fish_flows_resets_and_steps():
    _assert_close(_rollout_batch("python"), _rollout_batch("c"))


def test_batch_c_is_bitwise_the_same_on_one_or_two_threads():
    assert np.array_equal(_rollout_batch("c", nthread=1, seconds=3.0), _rollout_batch("c", nthread=2, seconds=3.0))


def test_c_fish_is_the_batch_fish_0():
    p = FishPlant(flow="lateral=0.2", seed=5, backend="c")
    b = PlantBatch(3, flow="lateral=0.2", seed=5, backend="c")
    for k in range(400):
        sp = _gait(k * 0.005, 3)
        p.step(sp[0], 5)
        b.step(sp, 5)
    assert np.array_equal(p.pose(), b.pose()[0]) and p.energy_j == b.energy_j[0]


def test_backend_choice_and_errors(monkeypatch):
    with pytest.raises(ValueError, match="backend must be one of"):
        FishPlant(backend="fortran")
    monkeypatch.setenv("PDFS_PLANT_BACKEND", "python")
    assert FishPlant().backend == "python"
    assert FishPlant(backend="c").backend == "c"  # an explicit choice wins over the environment


def test_no_compiler_falls_back_with_a_warning_unless_c_is_asked_for(monkeypatch, tmp_path, caplog):
    monkeypatch.setattr(cstep, "_lib", None)
    monkeypatch.setattr(plant_engine, "_fallback_logged", False)
    monkeypatch.setenv("PDFS_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.delenv("PDFS_PLANT_BACKEND", raising=False)
    with caplog.at_level("WARNING"):
        assert FishPlant().backend == "python"
    assert "C plant kernel unavailable" in caplog.text and "no-such-cc" in caplog.text
    with pytest.raises(cstep.PlantBackendUnavailable, match="not an executable compiler"):
        FishPlant(backend="c")


def test_a_gust_table_too_short_is_an_error_not_a_read_past_its_end(monkeypatch):
    p = FishPlant(flow="inflow=0.05,gust=0.2:0.01", seed=0, backend="c")  # 64 values: 0.64 s
    monkeypatch.setattr(p._e._c, "_ensure_gusts", lambda t_max: None)
    with pytest.raises(RuntimeError, match="gust table"):
        p.step((0.1, 0.0, 0.0), 1000)


def test_a_closed_batch_refuses_to_step_and_a_forked_child_gets_its_own_threads():
    import os

    b = PlantBatch(4, seed=0, nthread=2, backend="c")
    b.step((0.1, 0.0, 0.0), 5)
    ref = PlantBatch(4, seed=0, nthread=2, backend="c")
    ref.step((0.1, 0.0, 0.0), 5)
    ref.step((0.2, 0.0, 0.0), 50)
    pid = os.fork()
    if pid == 0:  # the child: the parent's worker thread does not exist here
        try:
            b.step((0.2, 0.0, 0.0), 50)
            os._exit(0 if np.array_equal(b.pose(), ref.pose()) else 1)
        except BaseException:  # noqa: BLE001 - report through the exit code
            os._exit(2)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    b.close()
    with pytest.raises(RuntimeError, match="closed"):
        b.step((0.1, 0.0, 0.0), 5)


def test_the_constants_the_c_file_keeps_are_checked_against_their_python_sources(monkeypatch):
    from pdfs_plant import wake

    lib = cstep.load()
    cstep._check_constants(lib, cstep.library_path())  # as loaded: equal
    monkeypatch.setattr(wake, "JONES_A", (0.165, 0.336))
    with pytest.raises(RuntimeError, match="differ from the Python model"):
        cstep._check_constants(lib, cstep.library_path())
