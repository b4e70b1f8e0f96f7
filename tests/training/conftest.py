"""Training tests: torch on one thread (the machine is shared); torch is required."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training tests need the train extra: pip install -e '.[train]'")
torch.set_num_threads(1)

STATE_FIELDS = ["u_mean", "v_mean", "r_mean", "p_mean", "t_cyc", "u_end", "v_end", "r_end"]


def make_random_surrogate(seed: int = 0, out_scale: float = 0.01):
    """A partitioned surrogate with random (untrained) experts, for env and PPO plumbing
    tests that must not depend on the plant."""
    from pdfs_train.surrogate.model import ResidualMLP
    from pdfs_train.surrogate.partitioned import Expert, Surrogate, ZScore

    ns = len(STATE_FIELDS)
    g = torch.Generator().manual_seed(seed)
    experts = []
    for _ in range(3):
        with torch.random.fork_rng():
            torch.manual_seed(int(torch.randint(0, 2**31, (1,), generator=g)))
            net = ResidualMLP(ns + 6, ns + 3, hidden=32, depth=2, dropout=0.0)
        y_mean = torch.zeros(ns + 3)
        y_mean[STATE_FIELDS.index("t_cyc")] = 0.0
        y_mean[ns] = 0.05  # forward displacement per cycle
        experts.append(Expert(net, ZScore(torch.zeros(ns + 6), torch.ones(ns + 6)),
                              ZScore(y_mean, torch.full((ns + 3,), out_scale))))
    s0 = np.zeros(ns, np.float32)
    s0[STATE_FIELDS.index("t_cyc")] = 0.4
    lo = torch.tensor([-0.5, -0.5, -3, 0, 0.15, -1, -1, -5], dtype=torch.float32)
    hi = torch.tensor([0.5, 0.5, 3, 20, 1.5, 1, 1, 5], dtype=torch.float32)
    return Surrogate(experts, "partitioned", ns, 0.05, meta={"state_fields": STATE_FIELDS, "s0": s0.tolist(),
                                                              "output_fields": STATE_FIELDS + ["dx", "dy", "dyaw"]},
                     state_lo=lo, state_hi=hi).eval()


@pytest.fixture
def random_surrogate():
    return make_random_surrogate()
