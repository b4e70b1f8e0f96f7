"""The calibration targets of issue #4 on the steady-gait grid of docs/plant.md.

Speed of about 0.5-1.5 body lengths per second over the action range, rising with f and A
where the servos follow; Strouhal number 0.2-0.4 at the efficient gaits; COT of the order of
1-5 there. The bounds below are the ones docs/plant.md states for the shipped constants; a
change of PlantParams that moves the plant out of them fails here (and needs a retrain).
"""

from __future__ import annotations

import numpy as np
import pytest

from pdfs_plant.sweep import sweep

F = [1.0, 2.0, 3.0, 4.0, 5.0]
A = [10.0, 20.0, 30.0]


@pytest.fixture(scope="module")
def grid():
    rows = sweep(freqs=F, amps_deg=A, duration=6.0, warmup=3.0)
    u = np.array([r["speed_bl_s"] for r in rows]).reshape(len(F), len(A))
    cot = np.array([r["cot"] for r in rows]).reshape(len(F), len(A))
    st = np.array([r["strouhal"] for r in rows]).reshape(len(F), len(A))
    return u, cot, st


def test_speed_band_over_the_action_range(grid):
    u, _, _ = grid
    assert 0.38 <= u.min() and u.max() <= 1.9, u
    inside = np.mean((u >= 0.5) & (u <= 1.5))
    assert inside >= 0.5, u  # most of the grid is inside the band; docs/plant.md names the rest


def test_speed_rises_with_f_and_a_where_the_servos_follow(grid):
    u, _, _ = grid
    assert np.all(np.diff(u[:, 0]) > 0), u[:, 0]  # 10 deg: the servos follow up to 5 Hz
    assert np.all(np.diff(u[:3, :], axis=1) > 0), u  # 1-3 Hz: faster with amplitude
    assert np.all(np.diff(u[:3, :], axis=0) > 0), u  # 1-3 Hz: faster with frequency


def test_strouhal_and_cot_at_the_efficient_gaits(grid):
    _, cot, st = grid
    best = np.argsort(cot.ravel())[:3]  # the three cheapest gaits
    assert np.all((st.ravel()[best] >= 0.2) & (st.ravel()[best] <= 0.4)), (st, cot)
    assert np.all(cot.ravel()[best] >= 0.8), cot  # of the order of 1
    assert np.all(cot <= 5.0), cot
