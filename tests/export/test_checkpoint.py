"""The pdfs-ckpt-1 checkpoint: save/load round trip, validation with clear errors, and the
seeded untrained checkpoint's determinism."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from pdfs_host.errors import PdfsError

torch = pytest.importorskip("torch")

from pdfs_train.export.checkpoint import (  # noqa: E402
    build_actor,
    build_critic,
    load_checkpoint,
    make_untrained_checkpoint,
    save_checkpoint,
)


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class RunningMeanStd:  # the shape of SB3's / CleanRL's running statistics
    def __init__(self):
        self.mean = np.linspace(-1, 1, 12)
        self.var = np.linspace(0.5, 2.0, 12)
        self.count = 123.0


def test_round_trip(tmp_path):
    actor = build_actor()
    path = save_checkpoint(
        tmp_path / "c.pt", actor, torch.zeros(3), build_critic(), RunningMeanStd(), {"ppo": {"lr": 3e-4}}, seed=3, stage="surrogate", git_rev="abc"
    )
    ck = load_checkpoint(path)
    assert ck.stage == "surrogate" and ck.seed == 3 and ck.git_rev == "abc" and not ck.untrained
    assert ck.config == {"ppo": {"lr": 3e-4}}
    assert ck.sha256 == _sha(path)
    for key, value in actor.state_dict().items():
        assert torch.equal(ck.actor_state[key], value)
    mean, inv_std = ck.normalisation()
    assert mean.dtype == np.float32 and inv_std.dtype == np.float32
    np.testing.assert_array_equal(inv_std, (1.0 / np.sqrt(RunningMeanStd().var + 1e-8)).astype(np.float32))
    with torch.no_grad():
        x = torch.randn(5, 12)
        assert torch.equal(ck.actor()(x), actor(x))


def test_numpy_obs_rms_accepted(tmp_path):
    """Training may store obs_rms as NumPy arrays (torch.load weights_only must accept it)."""
    path = tmp_path / "np.pt"
    payload = {
        "format": "pdfs-ckpt-1", "config": {}, "spec_id": "obs_v1", "actor": build_actor().state_dict(),
        "log_std": torch.zeros(3), "critic": build_critic().state_dict(),
        "obs_rms": {"mean": np.zeros(12), "var": np.ones(12), "count": np.float64(10.0)},
        "seed": 0, "stage": "refined", "git_rev": "x",
    }
    torch.save(payload, path)
    ck = load_checkpoint(path)
    np.testing.assert_array_equal(ck.obs_var, np.ones(12))


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda p: p.update(format="other"), "format"),
        (lambda p: p.update(spec_id="obs_v2"), "obs_v2"),
        (lambda p: p.pop("obs_rms"), "missing keys"),
        (lambda p: p["actor"].pop("4.bias"), "actor keys"),
        (lambda p: p["actor"].update({"0.weight": torch.zeros(32, 12)}), "[32, 12]"),
        (lambda p: p["actor"]["2.weight"].__setitem__((0, 0), float("nan")), "non-finite"),
        (lambda p: p["obs_rms"].update(var=torch.full((12,), -1.0, dtype=torch.float64)), "negative"),
        (lambda p: p["obs_rms"].update(mean=torch.zeros(11, dtype=torch.float64)), "obs_rms.mean"),
    ],
)
def test_bad_checkpoints_refused(tmp_path, mutate, words):
    payload = {
        "format": "pdfs-ckpt-1", "config": {}, "spec_id": "obs_v1", "actor": build_actor().state_dict(),
        "log_std": torch.zeros(3), "critic": build_critic().state_dict(),
        "obs_rms": {"mean": torch.zeros(12, dtype=torch.float64), "var": torch.ones(12, dtype=torch.float64), "count": 1.0},
        "seed": 0, "stage": "x", "git_rev": "x",
    }
    mutate(payload)
    path = tmp_path / "bad.pt"
    torch.save(payload, path)
    with pytest.raises(PdfsError) as info:
        load_checkpoint(path)
    assert words in str(info.value) and str(path) in str(info.value)


def test_not_a_checkpoint_refused(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a zip")
    with pytest.raises(PdfsError, match="not a loadable torch checkpoint"):
        load_checkpoint(junk)
    with pytest.raises(PdfsError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")


def test_untrained_checkpoint_is_deterministic(tmp_path):
    a = make_untrained_checkpoint(tmp_path / "a.pt", 0)
    b = make_untrained_checkpoint(tmp_path / "sub" / "b.pt", 0)
    c = make_untrained_checkpoint(tmp_path / "c.pt", 1)
    assert _sha(a) == _sha(b)
    assert _sha(a) != _sha(c)
    ck = load_checkpoint(a)
    assert ck.untrained and ck.stage == "untrained" and ck.config["untrained"] is True
