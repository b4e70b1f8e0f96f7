"""Configuration presets, files, errors; the `pdfs train` command."""

import json
import subprocess
import sys

import pytest

from pdfs_train.config import ConfigError, TrainConfig, full_config, load_config, quick_config


def test_presets_are_table3_and_round_trip():
    for cfg in (quick_config(), full_config()):
        assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    f = full_config()
    s, c = f.ppo, f.ppo_refine
    assert (s.batch_size, s.minibatch_size, s.lr, s.clip_coef, s.ent_coef, s.gamma, s.gae_lambda, s.vf_coef) == \
        (2048, 64, 3e-4, 0.20, 0.01, 0.995, 0.98, 0.5)
    assert (c.batch_size, c.minibatch_size, c.lr, c.clip_coef, c.ent_coef, c.gamma, c.gae_lambda, c.vf_coef) == \
        (512, 32, 1e-4, 0.15, 0.005, 0.995, 0.95, 0.5)
    sc = f.surrogate
    # Table 1's network in the full preset; the paper's schedule is the dataclass default, the
    # full preset's the faster one of issue 15 (docs/results.md section 1)
    assert (sc.depth, sc.hidden, sc.dropout, sc.weight_decay) == (3, 256, 0.1, 1e-5)
    from pdfs_train.config import SurrogateConfig

    d = SurrogateConfig()
    assert (d.depth, d.hidden, d.dropout, d.lr, d.weight_decay, d.batch_size, d.patience, d.lr_schedule) == \
        (3, 256, 0.1, 1e-3, 1e-5, 64, 30, "constant")
    assert (sc.lr, sc.batch_size, sc.lr_schedule, sc.max_epochs, sc.patience, sc.threads) == \
        (2e-3, 256, "cosine", 60, 15, 1)


def test_config_files_json_and_toml(tmp_path):
    (tmp_path / "a.toml").write_text('base = "quick"\nseed = 7\n[task]\nswim_mode = "II"\n[ppo]\ntotal_steps = 1000\n')
    c = load_config(tmp_path / "a.toml")
    assert c.seed == 7 and c.task.swim_mode == "II" and c.ppo.total_steps == 1000 and c.dataset.n_episodes == 60
    (tmp_path / "b.json").write_text(json.dumps({"dataset": {"n_episodes": 100}}))
    assert load_config(tmp_path / "b.json").dataset.n_episodes == 100        # base full


@pytest.mark.parametrize("text,msg", [
    ('{"ppo": {"nope": 1}}', "unknown config field"),
    ('{"ppo": {"minibatch_size": 100}}', "divide"),
    ('{"task": {"swim_mode": "III"}}', "swim_mode"),
    ('{"seed": "x"}', "integer"),
    ('{"base": "huge"}', "base"),
    ('{"refine": {"flows": ["", "wind=3"]}}', "refine.flows: unknown flow part 'wind'"),
    ('{"refine": {"flows": []}}', "refine.flows must hold 1 to"),
    ('{"base": "quick", "refine": {"flows": ["", "", "", "", "", "", "", "", "lateral=0.2"]}}', "refine.flows must hold 1 to"),
    ('{"eval": {"flows": ["gust=0.2"]}}', "eval.flows: gust needs a mean inflow"),
    ('{"surrogate": {"lr_schedule": "step"}}', "surrogate.lr_schedule must be 'constant' or 'cosine'"),
    ('{"surrogate": {"threads": 0}}', "surrogate.threads must be >= 1"),
])
def test_bad_config_files_name_the_field(tmp_path, text, msg):
    p = tmp_path / "c.json"
    p.write_text(text)
    with pytest.raises(ConfigError, match=msg):
        load_config(p)


def test_missing_config_is_explained():
    with pytest.raises(ConfigError, match="neither a preset"):
        load_config("nonexistent-config")


def _pdfs(*args, env_extra=None):
    code = "import sys; from pdfs_host.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)


def test_cli_reports_errors_in_one_line(tmp_path):
    r = _pdfs("train", "surrogate", "--config", "quick", "--out", str(tmp_path))
    assert r.returncode == 1 and "dataset.npz is missing" in r.stderr and "pdfs train dataset" in r.stderr
    r = _pdfs("train", "dataset", "--config", str(tmp_path / "x.toml"), "--out", str(tmp_path))
    assert r.returncode == 1 and "neither a preset" in r.stderr


def test_cli_without_torch_says_how_to_install(tmp_path):
    code = ("import sys; sys.modules['torch'] = None; from pdfs_host.cli import main; "
            f"sys.exit(main(['train', 'dataset', '--out', {str(tmp_path)!r}]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "pip install -e '.[train]'" in r.stderr


def test_every_config_file_in_the_repo_loads():
    """docs/results.md quotes runs of these files: each must still load and validate."""
    from pathlib import Path

    files = sorted((Path(__file__).parents[2] / "training" / "pdfs_train" / "configs").glob("*.toml"))
    assert len(files) >= 6
    for f in files:
        c = load_config(f)
        assert c.name == f.stem, f
        assert c.eval.seed_offset + c.seed == 10_000, f        # every run is judged on the same tasks
