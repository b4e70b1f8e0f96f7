"""`init_policy`: stage 1 starting from a policy checkpoint instead of a fresh network (a
curriculum, e.g. the whole tank from a policy of the ahead tasks)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from pdfs_train.config import quick_config
from pdfs_train.pipeline import PipelineError, Run, _make_ppo, load_policy, save_policy, stage_pretrain


def _run(tmp_path, random_surrogate, **cfg_kw):
    cfg = quick_config()
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, total_steps=cfg_kw.pop("steps", 0)), **cfg_kw)
    run = Run(cfg, tmp_path, log=lambda *_: None)
    random_surrogate.save(run.path("surrogate.pt"))
    return run


def _params(ppo) -> torch.Tensor:
    return ppo.agent.theta.clone()


def test_stage_1_starts_from_the_given_policy(tmp_path, random_surrogate):
    src_run = Run(quick_config(), tmp_path / "src", log=lambda *_: None)
    src = _make_ppo(src_run.cfg)
    src.agent.theta.add_(0.1)                          # not what a fresh network of the seed is
    src.obs_norm.rms.mean[:] = 0.5
    src.obs_norm.rms.count = 1e9                       # the phase's first observations barely move it
    save_policy(src_run, src, "pretrain", "policy_pretrain.pt")
    init = str(src_run.path("policy_pretrain.pt"))

    run = _run(tmp_path / "a", random_surrogate, init_policy=init)         # no steps: the start itself
    res = stage_pretrain(run)
    got = load_policy(run, "policy_pretrain.pt", "pretrain")
    assert torch.equal(_params(got), _params(src))
    assert abs(got.obs_norm.rms.mean - 0.5).max() < 1e-6 and got.obs_norm.rms.count >= 1e9
    assert res["init_policy"]["path"] == init and len(res["init_policy"]["sha256"]) == 64

    fresh = _run(tmp_path / "b", random_surrogate)
    assert stage_pretrain(fresh)["init_policy"] is None
    assert not torch.equal(_params(load_policy(fresh, "policy_pretrain.pt", "pretrain")), _params(src))

    # trained from it: the same result twice, and not the fresh start's
    a = _run(tmp_path / "c", random_surrogate, init_policy=init, steps=4096)
    b = _run(tmp_path / "d", random_surrogate, init_policy=init, steps=4096)
    stage_pretrain(a)
    stage_pretrain(b)
    pa, pb = (_params(load_policy(r, "policy_pretrain.pt", "pretrain")) for r in (a, b))
    assert torch.equal(pa, pb) and not torch.equal(pa, _params(src))


def test_a_missing_or_foreign_init_policy_is_one_error(tmp_path, random_surrogate):
    with pytest.raises(PipelineError, match="init_policy .* is missing"):
        stage_pretrain(_run(tmp_path / "a", random_surrogate, init_policy=str(tmp_path / "nope.pt")))
    bad = tmp_path / "bad.pt"
    torch.save({"weights": 1}, bad)
    with pytest.raises(PipelineError, match="is not a pdfs-ckpt-1 checkpoint"):
        stage_pretrain(_run(tmp_path / "b", random_surrogate, init_policy=str(bad)))
