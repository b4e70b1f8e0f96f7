"""The training side of the one seeding path (pdfs_core.seeding): torch generators and the
seeding of the global generators.

`seed_everything(seed)` seeds Python's `random`, NumPy's legacy global state and torch (if
it is installed), and switches torch to deterministic kernels. Everything that draws
randomness takes an explicit generator made from (seed, purpose) by `pdfs_core.seeding.derive_seed`:
`np_rng(seed, "dataset")`, `torch_gen(seed, "ppo")`. Two purposes never share a stream, and
the same (seed, purpose) always gives the same stream, independent of call order.
"""

from __future__ import annotations

import os
import random

import numpy as np

from pdfs_core.seeding import derive_seed, np_rng  # noqa: F401 (the one definition, re-exported)


def torch_gen(seed: int, purpose: str):
    import torch

    g = torch.Generator()
    g.manual_seed(derive_seed(seed, purpose))
    return g


def seed_everything(seed: int, threads: int | None = None) -> None:
    """Seeds the global generators and makes torch deterministic (call once per run)."""
    random.seed(derive_seed(seed, "python"))
    np.random.seed(derive_seed(seed, "numpy-global") % (2**32))
    os.environ.setdefault("PYTHONHASHSEED", str(seed))
    try:
        import torch
    except ImportError:
        return
    torch.manual_seed(derive_seed(seed, "torch-global"))
    torch.use_deterministic_algorithms(True, warn_only=True)
    if threads is not None:
        torch.set_num_threads(int(threads))
