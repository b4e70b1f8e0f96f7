"""The `quick` configuration end to end (dataset -> surrogate -> pretrain -> refine): real
properties of its results, not just that it runs."""

import json

import pytest
import torch

from pdfs_train.config import quick_config
from pdfs_train.pipeline import PipelineError, run_stage


def test_stage_needs_its_inputs(tmp_path):
    with pytest.raises(PipelineError, match="dataset.npz is missing"):
        run_stage("surrogate", quick_config(), tmp_path, log=lambda s: None)


@pytest.mark.slow
def test_quick_pipeline_learns(tmp_path):
    cfg = quick_config()
    lines = []
    for stage in ("dataset", "surrogate", "pretrain", "refine"):
        run_stage(stage, cfg, tmp_path, log=lines.append)
    rep = json.loads((tmp_path / "report.json").read_text())
    st = rep["stages"]
    assert rep["config"]["name"] == "quick"
    assert st["dataset"]["transitions"] == 60 * 24
    assert min(st["dataset"]["mode_counts"].values()) > 100          # every mode is populated
    part = st["surrogate"]["summary"]["partitioned"]
    for mode in ("const", "up", "down"):
        assert part["r2_train"][mode] > 0.85, (mode, part)
        assert part["r2_test"][mode] > 0.75, (mode, part)
    for kind in ("global_mlp", "global_resmlp"):
        assert st["surrogate"]["summary"][kind]["r2_test"]["all"] is not None
    drift = part["drift_test"]
    assert drift["1"]["pos_m"] < drift["10"]["pos_m"]                  # drift grows with K
    pre = st["pretrain"]
    assert pre["env_steps"] >= cfg.ppo.total_steps == 600_000
    assert pre["return_final"] > pre["return_first"] + 1.0             # the return improves
    assert pre["success_final"] > 0.5  # 0.87-0.99 with the c kernel and the numpy and torch ones since removed (300k steps: 0.06-0.75)
    ref = st["refine"]
    assert ref["plant_env_steps"] == 2 * 256
    assert ref["return_final"] is not None
    assert all(name in rep["artifacts"] for name in ("dataset.npz", "surrogate.pt", "policy_pretrain.pt", "policy_refine.pt"))
    ck = torch.load(tmp_path / "policy_refine.pt", map_location="cpu", weights_only=False)
    assert ck["format"] == "pdfs-ckpt-1" and ck["spec_id"] == "obs_v1" and ck["stage"] == "refine"
    assert ck["config"]["name"] == "quick" and ck["config"]["seed"] == 0
    assert sorted(ck["actor"]) == ["0.bias", "0.weight", "2.bias", "2.weight", "4.bias", "4.weight"]
    from pdfs_train.export.checkpoint import load_checkpoint

    loaded = load_checkpoint(tmp_path / "policy_refine.pt")           # what `pdfs export` accepts
    assert loaded.stage == "refine" and loaded.config["name"] == "quick"
