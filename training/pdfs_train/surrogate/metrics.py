"""Surrogate accuracy metrics (appendix A): R^2, MAE, Drift(K).

R^2 is computed per output dimension on the evaluated subset and averaged uniformly over the
dimensions (scikit-learn's `uniform_average`); the outputs mix units (m/s, W, s, m, rad), so a
pooled vector R^2 would only measure the largest-variance output. Dimensions whose target
variance in the subset is below `var_floor` (relative to the mean variance) are left out of the
average and reported as null. MAE is the mean absolute error per dimension divided by that
dimension's target standard deviation in the subset (scale-free, comparable across models).
"""

from __future__ import annotations

import numpy as np


def r2_per_dim(y: np.ndarray, yhat: np.ndarray, var_floor: float = 1e-6) -> list[float | None]:
    y = np.asarray(y, np.float64)
    yhat = np.asarray(yhat, np.float64)
    if y.shape != yhat.shape or y.ndim != 2:
        raise ValueError(f"r2 needs two (N, D) arrays of the same shape, got {y.shape} and {yhat.shape}")
    sst = ((y - y.mean(0)) ** 2).sum(0)
    sse = ((y - yhat) ** 2).sum(0)
    ref = max(float(sst.mean()), 1e-300)
    out: list[float | None] = []
    for d in range(y.shape[1]):
        out.append(None if sst[d] <= var_floor * ref or len(y) < 2 else float(1.0 - sse[d] / sst[d]))
    return out


def r2_score(y: np.ndarray, yhat: np.ndarray, var_floor: float = 1e-6) -> float:
    vals = [v for v in r2_per_dim(y, yhat, var_floor) if v is not None]
    return float(np.mean(vals)) if vals else float("nan")


def mae_scaled(y: np.ndarray, yhat: np.ndarray) -> float:
    y = np.asarray(y, np.float64)
    sd = y.std(0)
    sd = np.where(sd > 0, sd, 1.0)
    return float((np.abs(y - np.asarray(yhat, np.float64)) / sd).mean())
