"""Helpers for the reference-plant tests (plant/pdfs_plant, docs/plant.md)."""

from __future__ import annotations

import numpy as np
import pytest

from pdfs_plant import Cpg, FishPlant, PlantBatch, PlantParams


def drive(plant, f_hz, amp_deg, seconds, bias_deg=0.0, frame=5, steady=True, record=None):
    """Steps `plant` (FishPlant or PlantBatch) with cpg_v1 oscillators at a gait for `seconds`:
    CPG at 1 kHz, setpoints latched every `frame` ms. Returns the Cpg. `record(plant)` is called
    after each frame."""
    n = plant.n if isinstance(plant, PlantBatch) else 1
    cpg = Cpg(n)
    f = np.broadcast_to(np.asarray(f_hz, float), (n,))
    a = np.radians(np.broadcast_to(np.asarray(amp_deg, float), (n,)))
    b = np.radians(np.broadcast_to(np.asarray(bias_deg, float), (n,)))
    if steady:
        cpg.start_steady(f, a, b)
    else:
        cpg.queue_gait(f, a, b)
    for _ in range(int(round(seconds * 1000 / frame))):
        sp = cpg.theta()
        for _ in range(frame):
            cpg.step()
        plant.step(sp if n > 1 else sp[0], frame)
        if record is not None:
            record(plant)
    return cpg


@pytest.fixture
def drive_fn():
    return drive


@pytest.fixture(scope="session")
def params():
    return PlantParams()


def cruise(f_hz, amp_deg, seconds=4.0, u0=None, **kw):
    """Mean forward speed over the last half of a run started near cruise (u0)."""
    p = FishPlant(PlantParams(**kw))
    p.reset(velocity=(u0 if u0 is not None else 0.1 * f_hz * amp_deg / 20.0, 0.0, 0.0))
    xs = []
    drive(p, f_hz, amp_deg, seconds, record=lambda pl: xs.append((pl.t, pl.pose()[0])))
    xs = np.array(xs)
    i = len(xs) // 2
    return (xs[-1, 1] - xs[i, 1]) / (xs[-1, 0] - xs[i, 0])


@pytest.fixture
def cruise_fn():
    return cruise

