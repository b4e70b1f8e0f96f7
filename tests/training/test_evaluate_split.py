"""The evaluation stage's conditions as pool tasks (`pipeline.stage_evaluate`): the same
figures as `evaluate_all` in one process, on the serial pool and on two Ray workers."""

import dataclasses

import pytest

from pdfs_train import workers
from pdfs_train.config import quick_config
from pdfs_train.evaluate import evaluate_all
from pdfs_train.pipeline import Run, _make_ppo, load_policy, save_policy, stage_evaluate
from pdfs_train.workers import RayPool, SerialPool


def _figures(res):
    return {c: {k: {f: v for f, v in s.items() if f != "seconds"} for k, s in d.items()}
            for c, d in res["conditions"].items()}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    cfg = quick_config()
    cfg = dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, episodes=3, flows=("", "lateral=0.2"),
                                                            controllers=("policy",)))
    d = tmp_path_factory.mktemp("eval_split")
    run = Run(cfg, d, log=lambda *_: None)
    save_policy(run, _make_ppo(cfg), "refine", "policy_refine.pt")   # untrained: the plumbing is what counts
    want = _figures(evaluate_all(load_policy(run, "policy_refine.pt", "refine"), cfg, log=lambda *_: None))
    return cfg, d, want


def test_serial_split_equals_one_process(run_dir):
    cfg, d, want = run_dir
    got = stage_evaluate(Run(cfg, d, log=lambda *_: None, pool=SerialPool()))
    assert list(got["conditions"]) == ["still", "lateral=0.2"]
    assert _figures(got) == want
    assert all(s["policy"]["n"] == 3 for s in got["conditions"].values())


@pytest.mark.skipif(not workers.ray_available(), reason="Ray is not installed (pip install -e '.[ray]')")
def test_two_ray_workers_equal_one_process(run_dir):
    cfg, d, want = run_dir
    pool = RayPool(2)
    try:
        got = stage_evaluate(Run(cfg, d, log=lambda *_: None, pool=pool))
    finally:
        pool.close()
    assert _figures(got) == want
