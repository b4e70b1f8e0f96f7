"""The trained-range check of `pdfs trial`: the manifest's `trained_tasks` (pdfs_core.spec.trained_tasks),
the manifests kept by `pdfs flash` and found again by the board's policy hash (pdfs_host.policy_registry).
The warning itself, through a real trial against the emulator: tests/e2e/test_trials_e2e.py."""

from __future__ import annotations

import json
import shutil

import pytest

from pdfs_core.spec.trained_tasks import KEYS, from_task_config, outside
from pdfs_host import policy_registry

SHIPPED = {"dist_min_m": 0.5, "dist_max_m": 2.0, "lateral_max_m": 0.3, "horizon_min_s": 5.0, "horizon_max_s": 20.0,
           "speed_min_m_s": 0.035, "speed_max_m_s": 0.36}


def test_the_shipped_manifest_carries_the_training_task_ranges(repo_root):
    doc = json.loads((repo_root / "models" / "manifest.json").read_text())
    assert doc["trained_tasks"] == SHIPPED
    assert set(SHIPPED) == set(KEYS)


def test_from_task_config_reads_the_task_table_and_names_a_missing_key():
    task = {"dist_min": 0.5, "dist_max": 2.0, "lateral_max": 0.3, "horizon_min": 5.0, "horizon_max": 20.0,
            "feasible_speed": [0.035, 0.36], "success_radius": 0.1}
    assert from_task_config(task) == SHIPPED
    del task["lateral_max"]
    with pytest.raises(ValueError, match="lateral_max"):
        from_task_config(task)


@pytest.mark.parametrize("target, horizon, says", [
    ((1.5, 0.0), 12.0, []),                                  # inside
    ((2.0, -0.3), 10.0, []),                                 # on the edges
    ((-1.0, 0.0), 20.0, ["the target is -1 m ahead (trained: 0.5-2 m)"]),
    ((1.0, 0.9), 14.0, ["0.9 m to the side (trained: within 0.3 m)"]),
    ((1.0, 0.0), 4.0, ["the horizon is 4 s (trained: 5-20 s)"]),
    ((0.3, 0.0), 10.0, ["the target is 0.3 m ahead (trained: 0.5-2 m)", "it needs a mean speed of 0.030 m/s "
                                                                         "(trained: 0.035-0.36 m/s)"]),
    ((2.0, 0.0), 5.0, ["it needs a mean speed of 0.400 m/s (trained: 0.035-0.36 m/s)"]),
])
def test_outside_names_each_thing_outside_the_trained_tasks(target, horizon, says):
    assert outside(target, horizon, SHIPPED) == says


def test_outside_says_nothing_without_complete_ranges():
    assert outside((-5.0, 3.0), 60.0, {}) == []
    assert outside((-5.0, 3.0), 60.0, {k: v for k, v in SHIPPED.items() if k != "speed_max_m_s"}) == []


def test_flash_keeps_the_manifest_beside_the_blob_and_trial_finds_it_by_hash(tmp_path, monkeypatch, repo_root):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(policy_registry, "SHIPPED_MANIFESTS", ())
    out = tmp_path / "export"
    out.mkdir()
    shutil.copy(repo_root / "models" / "policy.bin", out / "policy.bin")
    doc = json.loads((repo_root / "models" / "manifest.json").read_text())
    doc["trained_tasks"]["lateral_max_m"] = 1.0          # a policy of its own, told apart by its ranges
    (out / "manifest.json").write_text(json.dumps(doc))
    h = doc["policy"]["hash"]
    assert policy_registry.lookup(h) is None               # nothing known yet
    assert policy_registry.remember(out / "policy.bin", "00" * 8) is None   # not this blob's manifest
    kept = policy_registry.remember(out / "policy.bin", h)
    assert kept == tmp_path / "cache" / "pdfs" / "policies" / f"{h}.json"
    assert policy_registry.lookup(h.upper())["trained_tasks"]["lateral_max_m"] == 1.0
    assert policy_registry.lookup("ff" * 8) is None
    # a blob with no manifest beside it: nothing kept, nothing fails
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(out / "policy.bin", lone / "policy.bin")
    assert policy_registry.remember(lone / "policy.bin", h) is None


def test_the_shipped_policy_is_known_without_a_flash(tmp_path, monkeypatch, repo_root):
    # every board build carries the shipped policy as its default: its manifest is the repository's
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    doc = json.loads((repo_root / "models" / "manifest.json").read_text())
    assert policy_registry.lookup(doc["policy"]["hash"])["trained_tasks"] == SHIPPED


def test_the_whole_tank_policy_is_known_without_a_flash_from_this_host(tmp_path, monkeypatch, repo_root):
    # a board flashed with models/tank/policy.bin by another host: the repository's manifest says
    # what it was trained for, so `pdfs trial` warns by the tank's ranges, not by none
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    doc = json.loads((repo_root / "models" / "tank" / "manifest.json").read_text())
    tasks = policy_registry.lookup(doc["policy"]["hash"])["trained_tasks"]
    assert tasks["distribution"] == "tank" and tasks["horizon_max_s"] == 30.0
    assert outside((-1.0, 0.2), 14.0, tasks) == [] and outside((0.3, 0.3), 2.0, tasks) != []


def test_the_manifest_beside_a_host_policy_counts_only_when_it_lists_that_file(tmp_path, repo_root):
    import hashlib

    onnx = repo_root / "models" / "policy.onnx"
    sha = hashlib.sha256(onnx.read_bytes()).hexdigest()
    assert policy_registry.manifest_beside(onnx, sha)["trained_tasks"] == SHIPPED
    assert policy_registry.manifest_beside(onnx, "0" * 64) is None       # another file of that name
    other = tmp_path / "policy.onnx"
    other.write_bytes(b"not the exported model")
    shutil.copy(repo_root / "models" / "manifest.json", tmp_path / "manifest.json")
    assert policy_registry.manifest_beside(other, hashlib.sha256(other.read_bytes()).hexdigest()) is None
    assert policy_registry.manifest_beside(tmp_path / "lone.onnx", sha) is None


def test_a_whole_tank_policy_is_checked_by_distance_not_side():
    from pdfs_train.config import TaskConfig, TrainConfig

    task = TrainConfig.from_dict({"task": {"distribution": "tank"}}).task
    assert isinstance(task, TaskConfig)
    tasks = from_task_config(TrainConfig(task=task).to_dict()["task"])
    assert tasks["distribution"] == "tank" and set(KEYS) <= set(tasks)
    assert tasks["dist_max_m"] == 2.5 and tasks["horizon_max_s"] == 30.0 and tasks["speed_min_m_s"] == 0.0
    assert outside((-1.0, 0.9), 20.0, tasks) == []                 # behind and aside: trained
    assert outside((0.0, 0.0), 8.0, tasks) == []                   # holding station: trained
    assert outside((-2.4, 1.0), 40.0, tasks) == ["the target is 2.6 m away (trained: within 2.5 m)",
                                                 "the horizon is 40 s (trained: 5-30 s)"]
