"""The one seeding path of the training pipeline.

`seed_everything(seed)` seeds Python's `random`, NumPy's legacy global state and torch (if
it is installed), and switches torch to deterministic kernels. Everything that draws
randomness takes an explicit generator made here from (seed, purpose):
`np_rng(seed, "dataset")`, `torch_gen(seed, "ppo")`. Two purposes never share a stream, and
the same (seed, purpose) always gives the same stream, independent of call order.
"""

from __future__ import annotations

import hashlib
import os
import random

import numpy as np


def derive_seed(seed: int, purpose: str) -> int:
    """A 63-bit seed for `purpose`, a pure function of (seed, purpose)."""
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    h = hashlib.sha256(f"pdfs:{int(seed)}:{purpose}".encode()).digest()
    return int.from_bytes(h[:8], "little") & ((1 << 63) - 1)


def np_rng(seed: int, purpose: str) -> np.random.Generator:
    return np.random.default_rng(derive_seed(seed, purpose))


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
