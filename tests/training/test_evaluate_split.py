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


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    """A dataset with enough steady straight cycles for the baselines' speed map."""
    from pdfs_train.dataset import record

    cfg = quick_config()
    cfg = dataclasses.replace(cfg, dataset=dataclasses.replace(cfg.dataset, n_episodes=40, n_fish=20))
    path = tmp_path_factory.mktemp("eval_split_ds") / "dataset.npz"
    record(cfg, log=lambda *_: None).save(path)
    return path


def _two_controllers(d, dataset):
    cfg = quick_config()
    cfg = dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, episodes=3, flows=("", "lateral=0.2"),
                                                            controllers=("policy", "fixed_gait", "pid")))
    import shutil

    run = Run(cfg, d, log=lambda *_: None)
    shutil.copyfile(dataset, run.path("dataset.npz"))
    save_policy(run, _make_ppo(run.cfg), "refine", "policy_refine.pt")
    return run


def test_pieces_started_early_give_the_same_figures(tmp_path, small_dataset):
    """`all` starts the baselines' and the float policy's pieces beside the earlier stages
    (`submit_evaluation`); the stage's document is what one process gives."""
    from pdfs_train.pipeline import submit_evaluation

    run = _two_controllers(tmp_path, small_dataset)
    want = _figures(evaluate_all(load_policy(run, "policy_refine.pt", "refine"), run.cfg,
                                 dataset_path=run.path("dataset.npz"), log=lambda *_: None))
    assert submit_evaluation(run, ("fixed_gait", "pid", "policy_int8")) == ["fixed_gait", "pid"]  # no export: no int8
    assert len(run.early_eval) == 4
    got = stage_evaluate(run)
    assert run.early_eval == {}
    assert _figures(got) == want
    assert list(got["conditions"]["still"]) == ["policy", "fixed_gait", "pid"]
    assert got["speed_map"] is not None


def test_a_piece_whose_inputs_changed_after_it_started_is_run_again(tmp_path, small_dataset):
    """A piece started on one policy is not taken for another: the stage compares the digest
    of what the piece read with what the run holds now."""
    from pdfs_train.pipeline import submit_evaluation

    run = _two_controllers(tmp_path, small_dataset)
    submit_evaluation(run, ("policy",))
    ppo = _make_ppo(run.cfg)
    ppo.agent.theta.add_(0.05)             # another policy under the same name
    save_policy(run, ppo, "refine", "policy_refine.pt")
    calls = []
    pool = SerialPool()
    real = pool.result
    pool.result = lambda h: calls.append(h) or real(h)
    run.pool = pool
    got = stage_evaluate(run)
    assert calls == []                     # the stale pieces were not used
    want = _figures(evaluate_all(load_policy(run, "policy_refine.pt", "refine"), run.cfg,
                                 dataset_path=run.path("dataset.npz"), log=lambda *_: None))
    assert _figures(got) == want
