"""The surrogate's state at a decision (`STATE_FIELDS`, from the plant's ground truth) and
what it predicts (`OUTPUT_FIELDS`): the schema of the dataset (pdfs_train.dataset), the
surrogate and both environments (docs/training.md).

  u_mean, v_mean, r_mean   body-frame mean velocities over the cycle just ended (m/s, rad/s)
  p_mean                   mean electrical power over that cycle (W)
  t_cyc                    its duration (s)
  u_end, v_end, r_end      body velocities at the decision instant

The output is the increment [s_t+1 - s_t, dx, dy, dyaw]: dx, dy the displacement in the body
frame of the pose at decision t, dyaw the heading change (wrapped).
"""

from __future__ import annotations

STATE_FIELDS = ("u_mean", "v_mean", "r_mean", "p_mean", "t_cyc", "u_end", "v_end", "r_end")
OUTPUT_FIELDS = tuple(f"d_{f}" for f in STATE_FIELDS) + ("dx", "dy", "dyaw")
