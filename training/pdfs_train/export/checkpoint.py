"""The policy checkpoint `pdfs-ckpt-1` (docs/contracts.md section 6, "Checkpoint").

A `torch.save` dict: `format`, `config` (plain dict), `spec_id`, `actor` (state dict of
`nn.Sequential(Linear, Tanh, Linear, Tanh, Linear)`), `log_std`, `critic` (state dict),
`obs_rms: {mean, var, count}` (float64), `seed`, `stage`, `git_rev`.

Training writes it with `save_checkpoint(...)`; `pdfs export` reads it with
`load_checkpoint(path)`, which validates everything it will use and names what is wrong.
`make_untrained_checkpoint(path, seed)` writes a deterministic, seeded, *untrained* one
(CleanRL/SB3-style orthogonal init) for the tests and for the placeholder policy shipped
until a trained checkpoint exists.

    python -m pdfs_train.export.checkpoint --untrained --seed 0 OUT.pt
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pdfs_core.errors import PdfsError
from pdfs_core.spec import obs_v1

FORMAT = "pdfs-ckpt-1"
SPEC_ID = obs_v1.SPEC_ID
DIMS = (12, 64, 64, 3)
ACTOR_KEYS = ("0.weight", "0.bias", "2.weight", "2.bias", "4.weight", "4.bias")
UNTRAINED_STAGE = "untrained"


def _torch():
    try:
        import torch
    except ImportError as exc:
        raise PdfsError(
            "torch is not installed; checkpoints are torch files", hint="pip install -e '.[train]'"
        ) from exc
    return torch


def build_actor(dims=DIMS):
    """nn.Sequential(Linear, Tanh, Linear, Tanh, Linear) of the contract's shape."""
    nn = _torch().nn
    return nn.Sequential(
        nn.Linear(dims[0], dims[1]), nn.Tanh(), nn.Linear(dims[1], dims[2]), nn.Tanh(), nn.Linear(dims[2], dims[3])
    )


def build_critic(dims=DIMS):
    """The value network of the same trunk shape (not exported; stored for resuming)."""
    nn = _torch().nn
    return nn.Sequential(
        nn.Linear(dims[0], dims[1]), nn.Tanh(), nn.Linear(dims[1], dims[2]), nn.Tanh(), nn.Linear(dims[2], 1)
    )


@dataclass
class Checkpoint:
    """A loaded, validated checkpoint. Arrays are CPU torch tensors (actor, critic, log_std)
    and float64 NumPy arrays (obs_rms)."""

    path: Path | None
    sha256: str | None
    actor_state: dict
    log_std: Any
    critic_state: dict
    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    config: dict
    seed: int
    stage: str
    git_rev: str
    spec_id: str = SPEC_ID

    @property
    def untrained(self) -> bool:
        return self.stage == UNTRAINED_STAGE

    def actor(self):
        """A fresh actor module holding the checkpoint's weights (eval mode)."""
        module = build_actor()
        module.load_state_dict(self.actor_state)
        return module.eval()

    def normalisation(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean, inv_std) as float32, computed as contracts.md 5 says:
        inv_std = float32(1 / sqrt(var + 1e-8))."""
        mean = self.obs_mean.astype(np.float32)
        inv_std = (1.0 / np.sqrt(self.obs_var.astype(np.float64) + 1e-8)).astype(np.float32)
        return mean, inv_std


def _as_state_dict(module_or_state) -> dict:
    torch = _torch()
    state = module_or_state.state_dict() if hasattr(module_or_state, "state_dict") else dict(module_or_state)
    return {k: torch.as_tensor(v).detach().to("cpu").clone() for k, v in state.items()}


def _rms_field(obs_rms, name: str) -> Any:
    if isinstance(obs_rms, Mapping):
        if name not in obs_rms:
            raise ValueError(f"obs_rms has no '{name}'")
        return obs_rms[name]
    return getattr(obs_rms, name)  # e.g. SB3 RunningMeanStd


def _git_rev() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def _plain_config(config) -> dict:
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        config = config.to_dict() if hasattr(config, "to_dict") else dataclasses.asdict(config)
    if not isinstance(config, Mapping):
        raise TypeError(f"config must be a dict or a dataclass, got {type(config).__name__}")
    config = json.loads(json.dumps(config, sort_keys=True))  # plain JSON types only (raises otherwise)
    return config


def save_checkpoint(
    path,
    actor,
    log_std,
    critic,
    obs_rms,
    config,
    seed: int,
    stage: str,
    git_rev: str | None = None,
    spec_id: str = SPEC_ID,
) -> Path:
    """Writes a `pdfs-ckpt-1` checkpoint (atomically: a temporary file, then a rename).

    actor / critic: modules or state dicts (the actor of the contract's shape, keys
    0.weight .. 4.bias); log_std: tensor or array [3]; obs_rms: a dict {mean, var, count}
    or an object with those attributes (e.g. SB3's RunningMeanStd); config: a plain dict or
    a dataclass (TrainConfig: its to_dict()); stage: e.g. "surrogate", "refined".
    The result is validated by loading it back, so a checkpoint that `pdfs export` would
    refuse is never written.
    """
    torch = _torch()
    path = Path(path)
    payload = {
        "format": FORMAT,
        "config": _plain_config(config),
        "spec_id": str(spec_id),
        "actor": _as_state_dict(actor),
        "log_std": torch.as_tensor(np.asarray(log_std, dtype=np.float32) if not hasattr(log_std, "detach") else log_std)
        .detach()
        .to("cpu", torch.float32)
        .clone(),
        "critic": _as_state_dict(critic),
        "obs_rms": {
            "mean": torch.as_tensor(np.asarray(_rms_field(obs_rms, "mean"), dtype=np.float64)),
            "var": torch.as_tensor(np.asarray(_rms_field(obs_rms, "var"), dtype=np.float64)),
            "count": float(_rms_field(obs_rms, "count")),
        },
        "seed": int(seed),
        "stage": str(stage),
        "git_rev": git_rev if git_rev is not None else _git_rev(),
    }
    buffer = io.BytesIO()  # a file object: the archive's inner folder is "archive", not the file name
    torch.save(payload, buffer)
    data = buffer.getvalue()
    _validate(payload, source=str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return path


def _numpy_safe_globals() -> list:
    """NumPy types torch.load(weights_only=True) must accept for obs_rms stored as arrays."""
    found = []
    for modname, attr in (
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
    ):
        try:
            module = __import__(modname, fromlist=[attr])
            found.append(getattr(module, attr))
        except (ImportError, AttributeError):
            pass
    found.extend(getattr(np.dtypes, n) for n in ("Float64DType", "Float32DType", "Int64DType") if hasattr(np.dtypes, n))
    return found


def load_checkpoint(path) -> Checkpoint:
    """Loads and validates a checkpoint (weights_only: no code in the file is run)."""
    import hashlib

    torch = _torch()
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise PdfsError(f"checkpoint {path} does not exist", hint="pass the .pt file written by training") from None
    except OSError as exc:
        raise PdfsError(f"cannot read checkpoint {path}: {exc.strerror}", hint="check the path") from None
    try:
        with torch.serialization.safe_globals(_numpy_safe_globals()):
            payload = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        raise PdfsError(
            f"checkpoint {path} is not a loadable torch checkpoint: {str(exc).splitlines()[0]}",
            hint="pass a pdfs-ckpt-1 file written by pdfs_train.export.checkpoint.save_checkpoint",
        ) from None
    _validate(payload, source=str(path))
    rms = payload["obs_rms"]
    return Checkpoint(
        path=path,
        sha256=hashlib.sha256(data).hexdigest(),
        actor_state={k: torch.as_tensor(v).to(torch.float32) for k, v in payload["actor"].items()},
        log_std=torch.as_tensor(payload["log_std"]),
        critic_state=dict(payload["critic"]),
        obs_mean=np.asarray(_to_numpy(rms["mean"]), dtype=np.float64),
        obs_var=np.asarray(_to_numpy(rms["var"]), dtype=np.float64),
        obs_count=float(_to_numpy(rms["count"])),
        config=dict(payload["config"]),
        seed=int(payload["seed"]),
        stage=str(payload["stage"]),
        git_rev=str(payload["git_rev"]),
        spec_id=str(payload["spec_id"]),
    )


def _to_numpy(value) -> np.ndarray:
    if hasattr(value, "detach"):
        return value.detach().cpu().numpy()
    return np.asarray(value)


def _validate(payload, source: str) -> None:
    def bad(what: str, hint: str = "re-save it with pdfs_train.export.checkpoint.save_checkpoint") -> PdfsError:
        return PdfsError(f"checkpoint {source}: {what}", hint=hint)

    if not isinstance(payload, Mapping):
        raise bad(f"holds a {type(payload).__name__}, not a dict")
    if payload.get("format") != FORMAT:
        raise bad(f"format is {payload.get('format')!r}, expected {FORMAT!r}")
    missing = [k for k in ("config", "spec_id", "actor", "log_std", "critic", "obs_rms", "seed", "stage", "git_rev") if k not in payload]
    if missing:
        raise bad(f"missing keys {missing}")
    if payload["spec_id"] != SPEC_ID:
        raise bad(
            f"spec_id is {payload['spec_id']!r}; this exporter and the firmware implement {SPEC_ID!r}",
            hint="train on the obs_v1 observation spec",
        )
    if not isinstance(payload["config"], Mapping):
        raise bad("config is not a dict")
    actor = payload["actor"]
    if not isinstance(actor, Mapping) or sorted(actor) != sorted(ACTOR_KEYS):
        keys = sorted(actor) if isinstance(actor, Mapping) else type(actor).__name__
        raise bad(
            f"actor keys are {keys}, expected {list(ACTOR_KEYS)} (nn.Sequential(Linear, Tanh, Linear, Tanh, Linear))"
        )
    expected = {
        "0.weight": (DIMS[1], DIMS[0]),
        "0.bias": (DIMS[1],),
        "2.weight": (DIMS[2], DIMS[1]),
        "2.bias": (DIMS[2],),
        "4.weight": (DIMS[3], DIMS[2]),
        "4.bias": (DIMS[3],),
    }
    for key, shape in expected.items():
        arr = _to_numpy(actor[key])
        if tuple(arr.shape) != shape:
            raise bad(
                f"actor {key} has shape {list(arr.shape)}, expected {list(shape)} (dims {list(DIMS)})",
                hint="the firmware runs a 12-64-64-3 policy; train one of that shape",
            )
        if not np.all(np.isfinite(arr)):
            raise bad(f"actor {key} holds non-finite values", hint="the training run diverged; use an earlier checkpoint")
    log_std = _to_numpy(payload["log_std"])
    if log_std.shape != (DIMS[3],):
        raise bad(f"log_std has shape {list(log_std.shape)}, expected [{DIMS[3]}]")
    rms = payload["obs_rms"]
    if not isinstance(rms, Mapping) or any(k not in rms for k in ("mean", "var", "count")):
        raise bad("obs_rms must be a dict with mean, var, count")
    mean, var = _to_numpy(rms["mean"]), _to_numpy(rms["var"])
    for name, arr in (("mean", mean), ("var", var)):
        if arr.shape != (DIMS[0],):
            raise bad(f"obs_rms.{name} has shape {list(arr.shape)}, expected [{DIMS[0]}]")
        if not np.all(np.isfinite(arr)):
            raise bad(f"obs_rms.{name} holds non-finite values", hint="the training run diverged; use an earlier checkpoint")
    if np.any(var < 0):
        raise bad("obs_rms.var has negative entries")
    count = float(_to_numpy(rms["count"]))
    if not math.isfinite(count) or count <= 0:
        raise bad(f"obs_rms.count is {count}, expected > 0")


# ---- the untrained placeholder ---------------------------------------------------------------


def _orthogonal(rows: int, cols: int, gain: float, rng: np.random.Generator) -> np.ndarray:
    """A (rows, cols) matrix with orthonormal rows or columns, times gain.

    Modified Gram-Schmidt on uniform draws, with every dot product summed by math.fsum
    (correctly rounded): the same bits on every machine and thread count, unlike a LAPACK
    QR (torch.nn.init.orthogonal_ gave different bits with 1 and 2 threads here).
    """
    tall = rows >= cols
    n, k = (rows, cols) if tall else (cols, rows)
    a = rng.uniform(-1.0, 1.0, size=(n, k))
    q = np.zeros((n, k))
    for j in range(k):
        v = a[:, j].copy()
        for i in range(j):
            v = v - math.fsum(q[:, i] * v) * q[:, i]
        q[:, j] = v / math.sqrt(math.fsum(v * v))
    return gain * (q if tall else q.T)


def make_untrained_checkpoint(path, seed: int = 0) -> Path:
    """A deterministic, seeded, UNTRAINED checkpoint (stage "untrained").

    Actor and critic: orthogonal weights (gain sqrt(2) on hidden layers, 0.01 on the actor
    output, 1 on the critic output), zero biases (CleanRL/SB3 PPO init), drawn from
    `pdfs_train.seeding.np_rng(seed, "untrained-policy")`. obs_rms: mean and variance of
    the documented obs_v1 calibration distribution (`calibration.OBS_V1_RANGES`), so the
    normalisation is plausible. Same seed, same bytes (on any machine and thread count).
    """
    torch = _torch()
    from pdfs_train.export.calibration import OBS_V1_RANGES, uniform_moments
    from pdfs_train.seeding import np_rng

    rng = np_rng(seed, "untrained-policy")
    actor, critic = build_actor(), build_critic()
    with torch.no_grad():
        for net, out_gain in ((actor, 0.01), (critic, 1.0)):
            linears = [m for m in net if isinstance(m, torch.nn.Linear)]
            for i, layer in enumerate(linears):
                gain = out_gain if i == len(linears) - 1 else math.sqrt(2.0)
                rows, cols = layer.weight.shape
                layer.weight.copy_(torch.from_numpy(_orthogonal(rows, cols, gain, rng).astype(np.float32)))
                layer.bias.zero_()
    mean, var = uniform_moments(OBS_V1_RANGES)
    config = {
        "name": "untrained",
        "untrained": True,
        "seed": int(seed),
        "init": "orthogonal (gain sqrt(2) hidden, 0.01 actor output), zero bias",
        "obs_rms": "moments of pdfs_train.export.calibration.OBS_V1_RANGES",
        "note": "placeholder policy: NOT trained; replace with a trained checkpoint and re-export",
    }
    return save_checkpoint(
        path,
        actor,
        torch.zeros(DIMS[3]),
        critic,
        {"mean": mean, "var": var, "count": 1.0e4},
        config,
        seed=seed,
        stage=UNTRAINED_STAGE,
        git_rev="none (untrained)",
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pdfs_train.export.checkpoint", description=__doc__.split("\n\n")[0])
    parser.add_argument("out", help="checkpoint file to write")
    parser.add_argument("--untrained", action="store_true", required=True, help="write the seeded untrained checkpoint")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        path = make_untrained_checkpoint(args.out, args.seed)
    except PdfsError as exc:
        print(exc.render("checkpoint"), file=sys.stderr)
        return exc.exit_code
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
