"""Many seeds, one choice (`pdfs_train.multiseed`, `pdfs_train.workers`): the same results
serially and as Ray tasks, a killed worker retried, Ctrl-C and --resume, the dataset's groups
split over workers, the choice rule, TensorBoard events and the plots.

The quick preset with a short stage 1 and one refinement round (2 seeds); Ray runs locally on
2 CPUs without a dashboard. The checkpoints are compared bitwise: stage 1 and the refinement
are deterministic on one thread (docs/training.md, Seeding and determinism)."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from pdfs_train import workers
from pdfs_train.config import quick_config
from pdfs_train.dataset import Dataset, record
from pdfs_train.multiseed import FAULT_ENV, choose, finished_seeds, parse_seeds, train_seeds
from pdfs_train.pipeline import PipelineError, run_stage
from pdfs_train.workers import RayPool, SerialPool, WorkersError, check_address, make_pool

needs_ray = pytest.mark.skipif(not workers.ray_available(), reason="Ray is not installed (pip install -e '.[ray]')")
SEEDS = [0, 1]


def small_config():
    c = quick_config()
    c.surrogate = dataclasses.replace(c.surrogate, max_epochs=3, global_baselines=False)
    c.ppo = dataclasses.replace(c.ppo, total_steps=8192)
    c.refine = dataclasses.replace(c.refine, rounds=1, plant_steps=256)
    c.eval = dataclasses.replace(c.eval, episodes=4, flows=("",), controllers=("policy",))
    return c.validate()


def quiet(line):
    pass


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    """The dataset and surrogate every seed shares (serial)."""
    d = tmp_path_factory.mktemp("shared")
    cfg = small_config()
    for s in ("dataset", "surrogate"):
        run_stage(s, cfg, d, log=quiet)
    return d


def with_shared(shared, dst):
    dst.mkdir(parents=True, exist_ok=True)
    for name in ("dataset.npz", "surrogate.pt", "surrogate_curves.json", "report.json"):
        shutil.copyfile(shared / name, dst / name)
    shutil.copytree(shared / "tb", dst / "tb")
    return dst


@pytest.fixture(scope="module")
def serial_run(shared, tmp_path_factory):
    """Seeds 0 and 1 one after another, the chosen one evaluated: the reference."""
    out = with_shared(shared, tmp_path_factory.mktemp("serial"))
    lines = []
    rep = train_seeds(small_config(), out, SEEDS, SerialPool(), log=lines.append, resume=True,
                      stages_after=("evaluate",))
    return out, rep, lines


def policy(out, seed):
    ck = torch.load(out / "seeds" / f"seed_{seed}" / "policy_refine.pt", map_location="cpu", weights_only=False)
    return ck


def assert_same_policy(a, b):
    for part in ("actor", "critic"):
        assert a[part].keys() == b[part].keys()
        for k in a[part]:
            assert torch.equal(a[part][k], b[part][k]), (part, k)
    assert torch.equal(a["log_std"], b["log_std"])
    for k in ("mean", "var"):
        assert np.array_equal(a["obs_rms"][k], b["obs_rms"][k])
    assert a["seed"] == b["seed"]


def curves(out, seed):
    st = json.loads((out / "seeds" / f"seed_{seed}" / "report.json").read_text())["stages"]
    drop = ("seconds", "wall_s")
    return [{k: v for k, v in e.items() if k not in drop} for e in st["pretrain"]["curve"] + st["refine"]["plant_curve"]]


def test_parse_seeds():
    assert parse_seeds("3") == [0, 1, 2] and parse_seeds("4-6") == [4, 5, 6] and parse_seeds("2-2") == [2]
    for bad in ("0", "x", "3-1", "-1", "1-x"):
        with pytest.raises(PipelineError, match="--seeds"):
            parse_seeds(bad)


def test_choice_is_plant_success_then_return_then_lower_seed():
    s = lambda succ, ret: {"plant_success": succ, "plant_return": ret}  # noqa: E731
    assert choose({0: s(0.5, 1.0), 1: s(0.75, -3.0), 2: s(0.25, 9.0)}, "plant") == 1
    assert choose({0: s(0.5, 1.0), 1: s(0.5, 2.0)}, "plant") == 1
    assert choose({3: s(0.5, 2.0), 1: s(0.5, 2.0)}, "plant") == 1
    assert choose({0: s(None, None), 1: s(0.0, -5.0)}, "plant") == 1


def test_choice_is_validation_success_then_lower_median_e_pos_then_lower_seed():
    s = lambda succ, e, plant=0.0: {"validation_success": succ, "validation_e_pos_median": e,  # noqa: E731
                                    "plant_success": plant, "plant_return": 0.0}
    assert choose({0: s(0.5, 0.1, plant=0.9), 1: s(0.75, 0.3), 2: s(0.25, 0.01)}) == 1   # the default rule
    assert choose({0: s(0.5, 0.2), 1: s(0.5, 0.1)}, "validation") == 1
    assert choose({3: s(0.5, 0.1), 1: s(0.5, 0.1)}, "validation") == 1
    assert choose({0: s(None, None, plant=1.0), 1: s(0.0, 2.0)}, "validation") == 1
    with pytest.raises(ValueError, match="unknown choice rule"):
        choose({0: s(0.5, 0.1)}, "evaluation")


def test_validation_tasks_are_the_same_for_every_seed_and_none_of_the_evaluations():
    from pdfs_train import validation
    from pdfs_train.evaluate import tank_eval_tasks

    cfg = small_config()
    cfg.eval = dataclasses.replace(cfg.eval, tasks="tank")
    cfg.select = dataclasses.replace(cfg.select, episodes_per_class=6)
    _, a = validation.tasks(cfg)
    _, b = validation.tasks(dataclasses.replace(cfg))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert np.bincount(a["task_class"]).tolist() == [6] * 5
    _, ev = tank_eval_tasks(cfg)
    key = lambda t: set(zip(*(np.round(t[k], 9) for k in ("target_x", "target_y", "horizon"))))  # noqa: E731
    assert not key(ev) & key(a)         # (station keeping's target is the start in both: the horizons differ)
    assert validation.flows(cfg) == cfg.eval.flows
    cfg.select = dataclasses.replace(cfg.select, flows=("inflow=0.05,gust=0.2",))
    assert validation.flows(cfg) == ("inflow=0.05,gust=0.2",)


def test_unreachable_address_is_one_clear_error():
    with pytest.raises(WorkersError, match=r"no Ray cluster at 127\.0\.0\.1:1") as e:
        check_address("127.0.0.1:1", timeout_s=1.0)
    assert "ray start --head" in e.value.hint
    with pytest.raises(WorkersError, match="is not HOST:PORT"):
        check_address("nowhere")


def _pdfs(*args):
    code = "import sys; from pdfs_host.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)


def test_cli_errors_are_one_line(tmp_path):
    cases = [(("all", "--seeds", "2", "--ray", "127.0.0.1:1"), "pdfs: error: no Ray cluster at 127.0.0.1:1"),
             (("refine", "--seeds", "2"), "pdfs: error: --seeds goes with `pdfs train all`"),
             (("all", "--seeds", "2", "--seed", "3"), "pdfs: error: --seed and --seeds together"),
             (("all", "--resume"), "pdfs: error: --resume goes with --seeds"),
             (("all", "--seeds", "2-1"), "pdfs: error: --seeds '2-1' is neither")]
    for args, msg in cases:
        r = _pdfs("train", *args, "--out", str(tmp_path / "x"))
        assert r.returncode == 1 and r.stderr.strip().splitlines() == [r.stderr.strip()], (args, r.stderr)
        assert r.stderr.startswith(msg), (args, r.stderr)
    r = _pdfs("train", "plot", str(tmp_path / "none"))
    assert r.returncode == 1 and "report.json does not exist" in r.stderr


def test_without_ray_the_pieces_run_one_after_another(monkeypatch):
    monkeypatch.setattr(workers, "ray_available", lambda: False)
    lines = []
    pool = make_pool(None, None, log=lines.append)
    assert isinstance(pool, SerialPool) and len(lines) == 1 and "Ray is not installed" in lines[0]
    with pytest.raises(WorkersError, match="needs Ray"):
        make_pool(None, "127.0.0.1:6379", log=lines.append)


@pytest.mark.slow
def test_serial_run_keeps_every_seed_and_exports_the_chosen(serial_run):
    out, rep, lines = serial_run
    assert sorted(rep["seeds"]) == ["0", "1"]
    summaries = {int(k): v for k, v in rep["seeds"].items()}
    assert rep["chosen"]["seed"] == choose(summaries, "validation")
    assert rep["chosen"]["rule"].startswith("validation success")
    for seed in SEEDS:
        val = json.loads((out / "seeds" / f"seed_{seed}" / "validation.json").read_text())
        assert val["validation"]["n"] == small_config().select.episodes      # one flow
        assert summaries[seed]["validation_success"] == val["validation"]["success"]
        assert val["settings"]["policy_sha256"] == summaries[seed]["policy_sha256"]
        assert val["settings"]["seed"] == small_config().seed        # the run's tasks, whichever seed swims them
    for seed in SEEDS:
        seed_rep = json.loads((out / "seeds" / f"seed_{seed}" / "report.json").read_text())
        assert seed_rep["config"]["seed"] == seed and {"pretrain", "refine"} <= set(seed_rep["stages"])
        assert summaries[seed]["plant_return"] == seed_rep["stages"]["refine"]["rounds"][-1]["plant_return"]
    assert not np.array_equal(policy(out, 0)["log_std"].numpy(), policy(out, 1)["log_std"].numpy()) or \
        not torch.equal(policy(out, 0)["actor"]["0.weight"], policy(out, 1)["actor"]["0.weight"])
    chosen = rep["chosen"]["seed"]
    assert (out / "policy_refine.pt").read_bytes() == (out / "seeds" / f"seed_{chosen}" / "policy_refine.pt").read_bytes()
    assert rep["stages"]["evaluate"]["policy"] == "policy_refine.pt"
    assert "dataset and surrogate: kept" in "\n".join(lines)


@needs_ray
@pytest.mark.slow
def test_ray_gives_the_same_seeds_and_dataset(shared, serial_run, tmp_path):
    ref, ref_rep, _ = serial_run
    out = tmp_path / "ray"
    pool = RayPool(2)
    try:
        # the dataset's groups of episodes over 2 workers: every array bitwise as on one
        ds_ray = record(small_config(), log=quiet, pool=pool)
        ds_one = Dataset.load(shared / "dataset.npz")
        for k in ("state", "action", "pose", "time", "energy", "split", "flow"):
            assert np.array_equal(getattr(ds_ray, k), getattr(ds_one, k)), k
        rep = train_seeds(small_config(), with_shared(shared, out), SEEDS, pool, log=quiet, resume=True,
                          stages_after=())
    finally:
        pool.close()
    for seed in SEEDS:
        assert_same_policy(policy(out, seed), policy(ref, seed))
        assert curves(out, seed) == curves(ref, seed)
    assert rep["chosen"]["seed"] == ref_rep["chosen"]["seed"]
    assert rep["workers"]["pool"] == "ray"


def _free_port() -> int:
    import socket

    with socket.socket() as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


def _driver(code: str, env: dict, timeout: float = 600) -> subprocess.CompletedProcess:
    """A driver process of its own: Ray reads RAY_AUTH_MODE and the token when it is imported,
    so a driver with other credentials than this test process's must be another process."""
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def two_node_cluster(tmp_path):
    """A Ray cluster as docs/training.md "On a cluster" builds one, on this machine: a head
    (`ray start --head`, token authentication on, as Ray 2.60 does by default) and a second
    node that joins it with `ray start --address` and the token, one CPU each, so that two
    seeds must run on two different nodes (raylets, object stores, worker pools), as on two
    machines. Yields the address and the environment of a driver that has the token. Torn
    down by signalling the two `ray start --block` process groups, never `ray stop` (which
    would stop every other Ray on the machine)."""
    import os
    import secrets
    import signal
    import time

    ray_bin = str(Path(sys.executable).with_name("ray"))
    port = _free_port()
    env = dict(os.environ, RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(16),
               RAY_USAGE_STATS_ENABLED="0")
    env.pop("RAY_ADDRESS", None)
    procs = []

    def start(*args, log):
        procs.append(subprocess.Popen([ray_bin, "start", *args, "--num-cpus=1", "--block"], env=env,
                                      stdout=open(tmp_path / log, "wb"), stderr=subprocess.STDOUT,
                                      start_new_session=True))

    try:
        start("--head", f"--port={port}", "--include-dashboard=false", "--disable-usage-stats", log="head.log")
        address = f"127.0.0.1:{port}"
        deadline = time.monotonic() + 90
        while True:
            try:
                check_address(address, timeout_s=1.0)
                break
            except WorkersError:
                if time.monotonic() > deadline or procs[0].poll() is not None:
                    pytest.fail(f"the Ray head did not start: {(tmp_path / 'head.log').read_text()[-2000:]}")
                time.sleep(0.5)
        start(f"--address={address}", log="node.log")
        wait = _driver(f"""
import time, ray
ray.init(address={address!r}, include_dashboard=False, log_to_driver=False)
t = time.monotonic()
while sum(1 for n in ray.nodes() if n["Alive"]) < 2 and time.monotonic() - t < 90:
    time.sleep(0.5)
print(sum(1 for n in ray.nodes() if n["Alive"]))
""", env, timeout=150)
        if wait.stdout.strip() != "2":
            pytest.fail(f"the second node did not join ({wait.stdout.strip()} nodes alive): {wait.stderr[-1500:]}"
                        f" {(tmp_path / 'node.log').read_text()[-1500:]}")
        yield address, env
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


@needs_ray
@pytest.mark.slow
def test_two_node_cluster_gives_the_same_seeds(shared, serial_run, tmp_path, two_node_cluster):
    """`--ray ADDRESS` for real: a driver joins a running two-node cluster with the cluster's
    token (make_pool, as `pdfs train all --ray` does), each seed runs on a node of its own,
    and every checkpoint and curve is bitwise the serial run's."""
    address, env = two_node_cluster
    ref, ref_rep, _ = serial_run
    out = with_shared(shared, tmp_path / "cluster")
    r = _driver(f"""
import json
from pathlib import Path
from pdfs_train.config import TrainConfig
from pdfs_train.multiseed import train_seeds
from pdfs_train.workers import make_pool
cfg = TrainConfig.from_dict(json.loads({json.dumps(json.dumps(small_config().to_dict()))}))
pool = make_pool(None, {address!r}, log=print)
try:
    rep = train_seeds(cfg, Path({str(out)!r}), {SEEDS!r}, pool, log=print, resume=True, stages_after=())
finally:
    pool.close()
print("RESULT", json.dumps({{"chosen": rep["chosen"]["seed"], "workers": rep["workers"]}}))
""", env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "workers: 2 Ray worker(s) on the cluster at " + address in r.stdout
    result = json.loads(r.stdout.split("RESULT ", 1)[1])
    nodes = set()
    for seed in SEEDS:
        assert_same_policy(policy(out, seed), policy(ref, seed))
        assert curves(out, seed) == curves(ref, seed)
        nodes.add(json.loads((out / "seeds" / f"seed_{seed}" / "report.json").read_text())["worker"]["node"])
    assert len(nodes) == 2 and None not in nodes, nodes
    assert result == {"chosen": ref_rep["chosen"]["seed"], "workers": {"pool": "ray", "workers": 2, "address": address}}


@needs_ray
def test_a_driver_without_the_token_is_refused_in_one_line(two_node_cluster, tmp_path):
    """The cluster has token authentication and `pdfs train` runs without RAY_AUTH_MODE=token:
    one line that names the token (docs/training.md), not Ray's traceback."""
    address, env = two_node_cluster
    env = {k: v for k, v in env.items() if k not in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN")}
    code = "import sys; from pdfs_host.cli import main; sys.exit(main(sys.argv[1:]))"
    r = subprocess.run([sys.executable, "-c", code, "train", "all", "--seeds", "2", "--ray", address,
                        "--out", str(tmp_path / "x")], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr[-2000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("pdfs: ")]
    assert lines and lines[0].startswith(f"pdfs: error: the Ray cluster at {address} refused this driver's token"), r.stderr[-2000:]


@needs_ray
@pytest.mark.slow
def test_killed_worker_is_retried_with_the_same_result(shared, serial_run, tmp_path, monkeypatch):
    ref, _, _ = serial_run
    marker = tmp_path / "killed"
    monkeypatch.setenv(FAULT_ENV, f"1:{marker}")     # the workers inherit it from the driver's Ray
    pool = RayPool(2)
    try:
        train_seeds(small_config(), with_shared(shared, tmp_path / "ray"), [1], pool, log=quiet, resume=True,
                    stages_after=())
    finally:
        pool.close()
    killed_pid = int(marker.read_text())                 # the first attempt died by SIGKILL ...
    seed_rep = json.loads((tmp_path / "ray" / "seeds" / "seed_1" / "report.json").read_text())
    assert seed_rep["worker"]["pid"] != killed_pid       # ... and another worker process ran it again
    assert_same_policy(policy(tmp_path / "ray", 1), policy(ref, 1))
    assert curves(tmp_path / "ray", 1) == curves(ref, 1)


@pytest.mark.slow
def test_interrupt_keeps_finished_seeds_and_resume_runs_the_rest(shared, serial_run, tmp_path):
    ref, ref_rep, _ = serial_run
    out = with_shared(shared, tmp_path / "run")
    cfg = small_config()

    def stop(seed, summary):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_seeds(cfg, out, SEEDS, SerialPool(), log=quiet, resume=True, stages_after=(), on_seed=stop)
    assert finished_seeds(out, cfg, SEEDS) == [0]
    ran = []
    lines = []
    rep = train_seeds(cfg, out, SEEDS, SerialPool(), log=lines.append, resume=True, stages_after=(),
                      on_seed=lambda seed, s: ran.append(seed))
    assert ran == [1]
    assert "seeds 0: finished before, kept" in "\n".join(lines)
    for seed in SEEDS:
        assert_same_policy(policy(out, seed), policy(ref, seed))
    timing = ("pretrain_s", "refine_s")
    assert ({k: {f: v for f, v in s.items() if f not in timing} for k, s in rep["seeds"].items()}
            == {k: {f: v for f, v in s.items() if f not in timing} for k, s in ref_rep["seeds"].items()})
    assert rep["chosen"]["seed"] == ref_rep["chosen"]["seed"]


@pytest.mark.slow
def test_changing_the_rule_and_resuming_chooses_again_without_training(shared, serial_run, tmp_path):
    """`select` is no stage's input: a resume with another rule keeps every seed and its
    validation, trains nothing, and chooses by the new rule; validations are deterministic."""
    ref, ref_rep, _ = serial_run
    out = with_shared(shared, tmp_path / "run")
    shutil.copytree(ref / "seeds", out / "seeds")
    cfg = small_config()
    cfg.select = dataclasses.replace(cfg.select, rule="plant")
    ran, lines = [], []
    rep = train_seeds(cfg, out, SEEDS, SerialPool(), log=lines.append, resume=True, stages_after=(),
                      on_seed=lambda seed, s: ran.append(seed))
    assert ran == [] and "seeds 0, 1: finished before, kept" in "\n".join(lines)
    assert rep["chosen"]["seed"] == choose({int(k): v for k, v in rep["seeds"].items()}, "plant")
    assert rep["chosen"]["rule"].startswith("refinement's plant success")
    assert rep["seeds"]["0"]["validation_success"] is None       # the plant rule validates nothing
    # back to the validation rule: the kept validations are reused, not run again
    lines = []
    rep = train_seeds(small_config(), out, SEEDS, SerialPool(), log=lines.append, resume=True, stages_after=())
    assert "validation of seed(s) 0, 1: kept" in "\n".join(lines)
    assert rep["chosen"]["seed"] == ref_rep["chosen"]["seed"]
    # a validation run afresh gives the same figures
    (out / "seeds" / "seed_1" / "validation.json").unlink()
    rep2 = train_seeds(small_config(), out, SEEDS, SerialPool(), log=quiet, resume=True, stages_after=())
    assert rep2["seeds"]["1"]["validation_success"] == ref_rep["seeds"]["1"]["validation_success"]
    assert rep2["seeds"]["1"]["validation_by_flow"] == ref_rep["seeds"]["1"]["validation_by_flow"]


@pytest.mark.slow
def test_report_md_has_the_per_seed_table(serial_run, capsys):
    from pdfs_train import report_md

    out, rep, _ = serial_run
    assert report_md.main([str(out)]) == 0
    text = capsys.readouterr().out
    chosen = rep["chosen"]["seed"]
    assert f"chosen: seed {chosen} " in text
    for seed, s in rep["seeds"].items():
        row = next(line for line in text.splitlines() if line.startswith(f"| {seed}"))
        assert row.startswith(f"| {seed} (chosen) |") == (int(seed) == chosen)
        assert f"| {s['plant_return']:.3f} |" in row and s["policy_sha256"][:12] in row


@pytest.mark.slow
def test_tensorboard_events_hold_the_report_curves(serial_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, _, _ = serial_run
    for seed in SEEDS:
        d = out / "seeds" / f"seed_{seed}"
        st = json.loads((d / "report.json").read_text())["stages"]
        ea = EventAccumulator(str(d / "tb" / "pretrain")).Reload()
        ret = [(e.step, e.value) for e in ea.Scalars("pretrain/return")]
        want = [(c["env_steps"], c["ep_return"]) for c in st["pretrain"]["curve"] if c["ep_return"] is not None]
        assert [s for s, _ in ret] == [s for s, _ in want]
        assert np.allclose([v for _, v in ret], [v for _, v in want], rtol=1e-6)   # float32 in the events
        ea = EventAccumulator(str(d / "tb" / "refine")).Reload()
        assert {"refine/plant/return", "refine/plant/pg_loss", "refine/round/plant_return",
                "refine/round/relative_to_stage1", "refine/surrogate/v_loss"} <= set(ea.Tags()["scalars"])
    ea = EventAccumulator(str(out / "tb" / "surrogate")).Reload()
    curves_json = json.loads((out / "surrogate_curves.json").read_text())
    val = [e.value for e in ea.Scalars("surrogate/partitioned/up/val_loss")]
    assert np.allclose(val, [h[1] for h in curves_json["partitioned"]["up"]], rtol=1e-6)


@pytest.mark.slow
def test_plot_draws_one_figure_per_stage(serial_run):
    from pdfs_train.plots import plot_run

    out, _, _ = serial_run
    paths = plot_run(out)
    assert [p.name for p in paths] == ["surrogate.png", "pretrain.png", "refine.png"]
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


SMALL_TOML = """base = "quick"
[surrogate]
max_epochs = 3
global_baselines = false
[ppo]
total_steps = 8192
[refine]
rounds = 1
plant_steps = 256
[eval]
episodes = 4
flows = [""]
controllers = ["policy"]
"""


@needs_ray
@pytest.mark.slow
@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_ctrl_c_stops_the_cli_and_names_what_is_kept(shared, tmp_path, signame):
    """Ctrl-C, and SIGTERM the same way (a scheduler's stop; Ray's own handler would abort)."""
    import re
    import signal

    from pdfs_train.config import load_config

    (tmp_path / "small.toml").write_text(SMALL_TOML)
    assert load_config(tmp_path / "small.toml").to_dict() == small_config().to_dict()
    out = with_shared(shared, tmp_path / "run")       # --resume keeps this dataset and surrogate
    code = "import sys; from pdfs_host.cli import main; sys.exit(main(sys.argv[1:]))"
    p = subprocess.Popen([sys.executable, "-c", code, "train", "all", "--seeds", "0-2", "--workers", "2",
                          "--config", str(tmp_path / "small.toml"), "--out", str(out), "--resume"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines = []
    try:
        for line in p.stderr:
            lines.append(line)
            if "finished (1/3)" in line:
                p.send_signal(getattr(signal, signame))
                break
        _, rest = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, "".join(lines[-5:]) + rest
    assert "dataset and surrogate: kept" in "".join(lines)
    last = rest.strip().splitlines()[-1]
    m = re.match(r"pdfs: error: interrupted; (\d) of 3 seeds finished and kept in .*--resume\)$", last)
    assert m, last
    kept = finished_seeds(out, small_config(), [0, 1, 2])
    assert int(m.group(1)) == len(kept) and 1 <= len(kept) < 3
    assert not (out / "policy_refine.pt").exists()      # nothing chosen or exported


def _shard_rollout(pool, steps=30):
    from pdfs_train.config import TaskConfig
    from pdfs_train.envs.sharded_plant_env import ShardedPlantVecEnv

    task = TaskConfig(dist_min=0.5, dist_max=0.6, horizon_min=5.0, horizon_max=6.0)
    env = ShardedPlantVecEnv(8, task, 5, ["", "lateral=0.2"], 2, pool=pool)
    g = torch.Generator().manual_seed(0)
    out, eps = [env.reset_tensor()], []
    for _ in range(steps):
        out += list(env.step_tensor(torch.rand(8, 3, generator=g) * 2 - 1))
        eps += env.pop_episodes()
    env.close()
    return out, eps


@needs_ray
@pytest.mark.slow
def test_plant_shards_over_workers_are_bitwise_those_of_one(serial_run, tmp_path):
    ref, _, _ = serial_run
    one, eps_one = _shard_rollout(SerialPool())
    cfg = dataclasses.replace(small_config(), refine=dataclasses.replace(small_config().refine, plant_shards=2))
    for name in ("serial", "ray"):
        d = tmp_path / name
        d.mkdir()
        for f in ("surrogate.pt",):
            shutil.copyfile(ref / f, d / f)
        shutil.copyfile(ref / "seeds" / "seed_0" / "policy_pretrain.pt", d / "policy_pretrain.pt")
    pool = RayPool(2)
    try:
        two, eps_two = _shard_rollout(pool)
        run_stage("refine", cfg, tmp_path / "ray", log=quiet, pool=pool)
    finally:
        pool.close()
    assert len(eps_one) >= 8                       # every fish finished an episode
    assert all(torch.equal(a, b) for a, b in zip(one, two)) and eps_one == eps_two
    run_stage("refine", cfg, tmp_path / "serial", log=quiet)
    a, b = (torch.load(tmp_path / n / "policy_refine.pt", map_location="cpu", weights_only=False)
            for n in ("serial", "ray"))
    assert_same_policy(a, b)
    unsharded = policy(ref, 0)                     # 1 shard: other random streams, another policy
    assert not torch.equal(a["actor"]["0.weight"], unsharded["actor"]["0.weight"])


@needs_ray
@pytest.mark.slow
def test_a_worker_that_keeps_dying_is_one_error():
    def always_killed(x):               # a closure: Ray pickles it by value
        import os
        import signal

        os.kill(os.getpid(), signal.SIGKILL)

    pool = RayPool(1)
    try:
        with pytest.raises(WorkersError, match=r"running piece 7 died 4 times \(WorkerCrashedError\)"):
            list(pool.imap_unordered(always_killed, [(7, (0,))]))
    finally:
        pool.close()
