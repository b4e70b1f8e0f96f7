"""Fixtures of the export tests: checkpoints (the seeded untrained one and a "stress" one
with large weights and biases, whose actions saturate and whose tanh tables are used over
their whole range) and one full export of the stress checkpoint, shared by the tests."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

try:  # the blob tests run without torch; fixtures that need it skip without it
    import torch

    torch.set_num_threads(1)
except ImportError:
    torch = None

STRESS_SEED = 7

SHIPPED_POLICIES = ("models", "models/tank")
"""The folders of shipped policy artifacts (models/README.md): the default policy every board
build carries, and the whole-tank policy a lab flashes with `pdfs flash --policy
models/tank/policy.bin`. Every check of a shipped policy runs on each."""


@pytest.fixture(scope="module", params=SHIPPED_POLICIES)
def shipped_dir(request, repo_root) -> Path:
    """One folder of shipped artifacts (its manifest.json, policy.bin, policy_int8.onnx, ...)."""
    return repo_root / request.param


def make_stress_checkpoint(path: Path, seed: int = STRESS_SEED) -> Path:
    pytest.importorskip("torch")
    from pdfs_train.export.calibration import uniform_moments
    from pdfs_train.export.checkpoint import build_actor, build_critic, save_checkpoint
    from pdfs_train.seeding import torch_gen

    gen = torch_gen(seed, "test-stress-policy")
    actor = build_actor()
    with torch.no_grad():
        for layer in (actor[0], actor[2], actor[4]):
            fan_in = layer.weight.shape[1]
            layer.weight.copy_(torch.randn(layer.weight.shape, generator=gen) * (2.0 / math.sqrt(fan_in)))
            layer.bias.copy_(torch.randn(layer.bias.shape, generator=gen) * 0.5)
    mean, var = uniform_moments()
    return save_checkpoint(
        path, actor, torch.full((3,), -0.5), build_critic(), {"mean": mean, "var": var, "count": 5000.0},
        {"name": "stress", "purpose": "tests: large weights, saturating actions"}, seed=seed, stage="test",
        git_rev="test",
    )


@pytest.fixture(scope="session")
def untrained_ckpt(tmp_path_factory) -> Path:
    pytest.importorskip("torch")
    from pdfs_train.export.checkpoint import make_untrained_checkpoint

    return make_untrained_checkpoint(tmp_path_factory.mktemp("ckpt") / "untrained_seed0.pt", 0)


@pytest.fixture(scope="session")
def stress_ckpt(tmp_path_factory) -> Path:
    return make_stress_checkpoint(tmp_path_factory.mktemp("ckpt") / "stress.pt")


@pytest.fixture(scope="session")
def stress_export(tmp_path_factory, stress_ckpt):
    """(report, out_dir, vectors_header) of one export with the default 100,000 parity inputs."""
    from pdfs_train.export.pipeline import ExportOptions, export

    out = tmp_path_factory.mktemp("stress_export")
    lines: list[str] = []
    opts = ExportOptions(
        out_dir=out, vectors_header=out / "policy_vectors.h", n_calibration=512, command="test", log=lines.append
    )
    report = export(stress_ckpt, opts)
    return report, out, lines


@pytest.fixture(scope="session")
def parity_obs():
    from pdfs_train.export.calibration import parity_observations
    from pdfs_train.seeding import np_rng

    return parity_observations(100_000, np_rng(123, "test-parity"))
