"""Observation spec `obs_v1` (docs/contracts.md section 5): the names, order and documented
ranges of the 12 features the policy sees, computed on board by `firmware/src/core/obs.c`,
in training by `pdfs_train.envs.obs` (the formulas) and logged by the host (`obs_*` columns).
"""

from __future__ import annotations

SPEC_ID = "obs_v1"
NAMES = ("tgt_fwd", "tgt_lat", "u_cyc", "v_cyc", "r_cyc", "t_left", "p_cyc",
         "a_prev0", "a_prev1", "a_prev2", "t_cyc", "fix_age")
OBS_DIM = len(NAMES)
FIX_AGE_MAX = 2.0
"""fix_age saturates here (s), and is this when there is no fix yet"""
CYCLE_FEATURES = (2, 3, 4, 6, 7, 8, 9, 10)
"""the features that are 0 at trial start (no cycle yet): u, v, r, p, a_prev, t_cyc"""

# (name, low, high, unit, where the range comes from) -- obs_v1, contracts.md 5
RANGES = (
    ("tgt_fwd", -0.5, 2.5, "m", "targets 0.5-2.0 m ahead (TaskConfig), approach and overshoot"),
    ("tgt_lat", -0.6, 0.6, "m", "lateral target offset up to 0.3 m, plus drift"),
    ("u_cyc", -0.1, 0.5, "m/s", "0.5-1.5 body lengths/s forward (0.13-0.38 m/s), noise, backing"),
    ("v_cyc", -0.15, 0.15, "m/s", "body-frame lateral slip"),
    ("r_cyc", -1.5, 1.5, "rad/s", "turning with a +-10 deg steering bias"),
    ("t_left", 0.0, 20.0, "s", "horizons 5-20 s"),
    ("p_cyc", 0.0, 6.0, "W", "three servos, mean electrical power"),
    ("a_prev0", -1.0, 1.0, "1", "previous action, freq"),
    ("a_prev1", -1.0, 1.0, "1", "previous action, amp"),
    ("a_prev2", -1.0, 1.0, "1", "previous action, steer"),
    ("t_cyc", 0.2, 1.0, "s", "cycle of a 1-5 Hz gait"),
    ("fix_age", 0.0, 0.2, "s", "50 Hz tracker with 30 ms latency (2 s before the first fix)"),
)
assert tuple(r[0] for r in RANGES) == NAMES

_TANK_WIDER = {
    "tgt_fwd": (-2.8, 2.8, "targets up to 2.5 m in any direction (task.tank), approach and overshoot"),
    "tgt_lat": (-2.8, 2.8, "targets up to 2.5 m in any direction, plus drift"),
    "t_left": (0.0, 30.0, "horizons 5-30 s"),
}
RANGES_TANK = tuple((n, *_TANK_WIDER[n][:2], u, _TANK_WIDER[n][2]) if n in _TANK_WIDER else (n, lo, hi, u, why)
                    for n, lo, hi, u, why in RANGES)
"""The same features' ranges under the whole-tank task distribution (`task.distribution =
"tank"`): the formulas are the same, only these documented ranges (and so a policy's own
normalisation and int8 calibration) widen; contracts.md 5, "Tasks over the whole tank"."""


def ranges_for(distribution: str = "ahead") -> tuple:
    """The documented ranges of a training task distribution (`ahead` or `tank`)."""
    if distribution not in ("ahead", "tank"):
        raise ValueError(f"unknown task distribution {distribution!r}; known: ahead, tank")
    return RANGES_TANK if distribution == "tank" else RANGES
