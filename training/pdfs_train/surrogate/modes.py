"""Mode classifier c(a_t, a_t-1) in {const, up, down} (paper eq. 4, appendix A).

The mode is the sign of the inter-cycle change of the frequency command a0 (act_v1: F = 3 + 2 a0
Hz), with a dead band: |a0_t - a0_t-1| <= tol is `const`. The default tolerance is 0.05 in
act_v1 units, i.e. 0.1 Hz, well above float32 rounding of a repeated command and below the
smallest switch the dataset schedules draw (docs/training.md). Amplitude and steering changes do
not change the mode. Works on NumPy arrays and torch tensors alike (same dtype back: int64).
"""

from __future__ import annotations

CONST, UP, DOWN = 0, 1, 2
MODE_NAMES = ("const", "up", "down")
DEFAULT_TOL = 0.05


def classify(a_t, a_prev, tol: float = DEFAULT_TOL):
    """Mode per row: a_t, a_prev shaped (..., 3) in act_v1 units."""
    if tol <= 0:
        raise ValueError(f"mode tolerance must be > 0, got {tol}")
    if a_t.shape[-1] != 3 or a_prev.shape[-1] != 3:
        raise ValueError(f"actions must be shaped (..., 3) (act_v1), got {tuple(a_t.shape)} and {tuple(a_prev.shape)}")
    d = a_t[..., 0] - a_prev[..., 0]
    up = d > tol
    down = d < -tol
    mode = up * UP + down * DOWN
    if hasattr(mode, "long"):
        return mode.long()
    return mode.astype("int64")
