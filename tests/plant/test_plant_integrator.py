"""PlantParams.integrator: "euler" is the cheaper MuJoCo step offered beside the calibrated
"implicitfast"; it must keep the calibration table of docs/plant.md within its printed digits."""

from __future__ import annotations

import numpy as np
import pytest

from pdfs_plant import PlantParams, load_model
from pdfs_plant.sweep import sweep


def test_an_unknown_integrator_is_refused_by_name():
    with pytest.raises(ValueError, match="integrator must be one of implicitfast, euler"):
        load_model(PlantParams(integrator="rk4"))


def test_euler_keeps_the_steady_gaits_of_the_calibration_table():
    # a slow, a middle and the fastest corner of the table (docs/plant.md, "Calibration")
    kw = dict(freqs=[1.0, 3.0, 5.0], amps_deg=[10.0, 30.0])
    ref = sweep(**kw)
    eul = sweep(params=PlantParams(integrator="euler"), **kw)
    for key, tol in (("speed_m_s", 0.004), ("cot", 0.004), ("strouhal", 0.004), ("power_w", 0.003)):
        a = np.array([r[key] for r in ref])
        b = np.array([r[key] for r in eul])
        assert np.all(np.abs(b / a - 1) <= tol), (key, a, b)
    # and it is a different integration, not the same one under another name
    assert any(r["speed_m_s"] != s["speed_m_s"] for r, s in zip(ref, eul))
