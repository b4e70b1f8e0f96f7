"""CPG spec `cpg_v1` (docs/contracts.md section 3): the constants of the Hopf oscillator chain
that `firmware/src/core/cpg.c` runs (`PDFS_CPG_*` in firmware/include/pdfs/cpg.h) and its
NumPy port `pdfs_plant.cpg` steps; the shared vectors spec/vectors/cpg_v1.json check the two
against each other. The gait ranges it clamps into are act_v1's (`pdfs_core.spec.act_v1`)."""

from __future__ import annotations

import math

SPEC_ID = "cpg_v1"
JOINTS = 3
CPG_DT = 0.001
"""integration step, s (1 kHz)"""
CPG_A = 20.0
"""a: convergence gain of nu, r, b, 1/s"""
CPG_A_STOP = 40.0
"""a_stop: the gain of r and b during a stop, 1/s"""
CPG_W = 4.0
"""W: phase coupling between neighbours, 1/s"""
LAG = math.pi / 3.0
"""each joint lags the one ahead of it by this, rad"""
REST_EPS = 1e-3
"""at rest: R == 0, r < REST_EPS, |r_dot| < REST_EPS"""
