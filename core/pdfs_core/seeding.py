"""The one seeding path of pdfs (training, plant, emulator).

Everything that draws randomness takes an explicit generator made from (seed, purpose) by
`derive_seed`: `np_rng(seed, "dataset")` here, `torch_gen(seed, "ppo")` in pdfs_train.seeding
(torch is not a dependency of this package). Two purposes never share a stream, and the same
(seed, purpose) always gives the same stream, independent of call order.
`pdfs_train.seeding.seed_everything` seeds the global generators from the same function.
"""

from __future__ import annotations

import hashlib

import numpy as np


def derive_seed(seed: int, purpose: str) -> int:
    """A 63-bit seed for `purpose`, a pure function of (seed, purpose)."""
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    h = hashlib.sha256(f"pdfs:{int(seed)}:{purpose}".encode()).digest()
    return int.from_bytes(h[:8], "little") & ((1 << 63) - 1)


def np_rng(seed: int, purpose: str) -> np.random.Generator:
    return np.random.default_rng(derive_seed(seed, purpose))
