"""Observations for calibrating the int8 quantization and for the parity checks.

Calibration data (what sets the activation ranges of `quantize_static`) comes from, in this
order of preference:

1. a `.npy` file given by the user (`pdfs export --calibration FILE`): float array [N, 12]
   of raw obs_v1 features, e.g. observations logged from policy rollouts;
2. rollouts of the policy on the reference plant: `pdfs_train.envs.rollout_observations
   (policy, n, seed, task=...)` (trials of the checkpoint's own task distribution, still water);
3. the documented obs_v1 distribution below (`OBS_V1_RANGES`, or `RANGES_TANK` for a policy
   trained on the whole tank): each feature uniform over the range a trial produces, with a
   fraction of trial-start rows (cycle features 0, `fix_age` 2 s or fresh).

Parity inputs (`parity_observations`) are a different draw of the same distribution plus
a tenth of "wide" rows far outside it (up to 8 standard deviations, so every clip and
saturation path is exercised).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import sys
from pathlib import Path

import numpy as np

from pdfs_core.errors import PdfsError
from pdfs_core.spec.obs_v1 import CYCLE_FEATURES, OBS_DIM, RANGES as OBS_V1_RANGES  # noqa: F401 (checkpoint.py reads them here)
from pdfs_core.spec.obs_v1 import ranges_for

TRIAL_START_FRACTION = 0.05
WIDE_FRACTION = 0.1
WIDE_SIGMAS = 8.0


def uniform_moments(ranges=OBS_V1_RANGES) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance (float64) of the per-feature uniform distributions."""
    lo = np.array([r[1] for r in ranges], dtype=np.float64)
    hi = np.array([r[2] for r in ranges], dtype=np.float64)
    return (lo + hi) / 2.0, (hi - lo) ** 2 / 12.0


def task_ranges(task: dict | None):
    """The documented ranges of a training config's task table (plain dict; None: the default)."""
    return ranges_for((task or {}).get("distribution", "ahead"))


def sample_obs_v1(n: int, rng: np.random.Generator, ranges=OBS_V1_RANGES) -> np.ndarray:
    """n raw observations [n, 12] float32 from the documented obs_v1 distribution."""
    lo = np.array([r[1] for r in ranges])
    hi = np.array([r[2] for r in ranges])
    obs = rng.uniform(lo, hi, size=(n, OBS_DIM))
    start = rng.random(n) < TRIAL_START_FRACTION
    k = int(start.sum())
    if k:
        rows = obs[start]
        rows[:, list(CYCLE_FEATURES)] = 0.0
        rows[:, 5] = rng.uniform(5.0, hi[5], size=k)  # t_left = the horizon
        rows[:, 11] = np.where(rng.random(k) < 0.5, 2.0, rows[:, 11])  # no fix yet: 2 s
        obs[start] = rows
    return obs.astype(np.float32)


def parity_observations(n: int, rng: np.random.Generator, ranges=OBS_V1_RANGES) -> tuple[np.ndarray, np.ndarray]:
    """n parity inputs [n, 12] float32 and a bool mask of the in-distribution rows (the
    rest are wide rows: the distribution's mean + up to WIDE_SIGMAS standard deviations)."""
    n_wide = int(round(n * WIDE_FRACTION))
    inside = sample_obs_v1(n - n_wide, rng, ranges)
    mean, var = uniform_moments(ranges)
    wide = mean + np.sqrt(var) * rng.uniform(-WIDE_SIGMAS, WIDE_SIGMAS, size=(n_wide, OBS_DIM))
    obs = np.concatenate([inside, wide.astype(np.float32)])
    mask = np.zeros(n, dtype=bool)
    mask[: n - n_wide] = True
    order = rng.permutation(n)
    return obs[order], mask[order]


def load_calibration_npy(path) -> np.ndarray:
    """A user calibration file: float array [N, 12] of raw, finite obs_v1 features."""
    path = Path(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise PdfsError(f"calibration file {path} does not exist", hint="pass a .npy of raw observations [N, 12]") from None
    except (OSError, ValueError) as exc:
        raise PdfsError(f"calibration file {path} is not a readable .npy: {exc}", hint="save it with numpy.save") from None
    if arr.ndim != 2 or arr.shape[1] != OBS_DIM or arr.shape[0] < 1:
        raise PdfsError(
            f"calibration file {path} holds an array of shape {list(arr.shape)}, expected [N, {OBS_DIM}]",
            hint="one row per observation, the 12 raw obs_v1 features in contract order",
        )
    if not np.issubdtype(arr.dtype, np.floating):
        raise PdfsError(f"calibration file {path} has dtype {arr.dtype}, expected a float type", hint="save float32 observations")
    arr = arr.astype(np.float32)
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise PdfsError(
            f"calibration file {path}: {int(bad.sum())} rows hold NaN or infinity (first: row {int(np.argmax(bad))})",
            hint="drop those rows",
        )
    return arr


def rollout_source():
    """(`pdfs_train.envs.rollout_observations` or None, why not)."""
    try:
        envs = importlib.import_module("pdfs_train.envs")
    except ImportError as exc:
        return None, f"pdfs_train.envs cannot be imported ({exc})"
    fn = getattr(envs, "rollout_observations", None)
    return fn, ("" if fn is not None else "pdfs_train.envs has no rollout_observations")


def calibration_observations(policy, n: int, seed: int, npy=None, task: dict | None = None) -> tuple[np.ndarray, str]:
    """(observations [N, 12] float32, a description of where they came from).

    policy: a callable raw obs [B, 12] float32 -> action [B, 3] (the float policy), used
    for rollouts when the environments support them. task: the checkpoint's training task
    table (plain dict): the rollouts' task distribution and the fallback's ranges.
    """
    from pdfs_train.seeding import np_rng

    if npy is not None:
        obs = load_calibration_npy(npy)
        text = f"file {Path(npy).name} ({len(obs)} rows)"
        sidecar = Path(npy).with_suffix(".json")
        if sidecar.is_file():
            try:
                text += ": " + str(json.loads(sidecar.read_text())["source"])
            except (ValueError, KeyError, TypeError):
                raise PdfsError(f"{sidecar} is not a calibration description", hint="rewrite it with write_calibration") from None
        return obs, text
    rollout, why_not = rollout_source() if policy is not None else (None, "no policy to roll out")
    if rollout is not None:
        try:
            obs = np.asarray(rollout(policy, n, seed, task=task), dtype=np.float32)
        except ImportError as exc:  # e.g. the plant's MuJoCo missing: fall back, and say so
            rollout, why_not = None, f"rollouts unavailable ({exc})"
    if rollout is not None:
        if obs.ndim != 2 or obs.shape[1] != OBS_DIM:
            raise PdfsError(f"pdfs_train.envs.rollout_observations returned shape {list(obs.shape)}, expected [N, 12]")
        dist = (task or {}).get("distribution", "ahead")
        return obs, (f"policy rollouts on the reference plant (pdfs_train.envs.rollout_observations, {len(obs)} "
                     f"observations, seed {seed}" + (", whole-tank tasks)" if dist == "tank" else ")"))
    ranges = task_ranges(task)
    return sample_obs_v1(n, np_rng(seed, "export-calibration"), ranges), (
        f"obs_v1 documented distribution ({'RANGES_TANK' if ranges is not OBS_V1_RANGES else 'OBS_V1_RANGES'}, "
        f"{n} samples, seed {seed}); "
        f"no rollouts: {why_not}"
    )


def write_calibration(checkpoint, out, n: int, seed: int) -> str:
    """Rolls the checkpoint's float policy out on the reference plant and saves the
    observations (out, float32 [n, 12]) with a description beside it (out with .json).

    `pdfs export --calibration out` then calibrates on them; keeping them as a file makes
    the export reproducible while the plant code evolves (a changed plant changes rollouts).
    """
    from pdfs_train.export import onnx_export, quantize
    from pdfs_train.export.checkpoint import load_checkpoint

    ck = load_checkpoint(checkpoint)
    sess = quantize.session(onnx_export.export_onnx(ck))
    obs, source = calibration_observations(lambda o: quantize.run(sess, o), n, seed, task=ck.config.get("task"))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.save(out, obs)
    desc = {
        "source": f"{source}; policy of checkpoint sha256 {ck.sha256}",
        "checkpoint_sha256": ck.sha256,
        "rows": int(len(obs)),
        "seed": int(seed),
        "sha256": hashlib.sha256(out.read_bytes()).hexdigest(),
    }
    out.with_suffix(".json").write_text(json.dumps(desc, indent=2, sort_keys=True) + "\n")
    return source


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m pdfs_train.export.calibration",
        description="write calibration observations from policy rollouts (for pdfs export --calibration)",
    )
    parser.add_argument("checkpoint")
    parser.add_argument("--out", required=True, help="the .npy to write (a .json description goes beside it)")
    parser.add_argument("--n", type=int, default=4096, help="observations (default 4096)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        import torch

        torch.set_num_threads(1)
        print(write_calibration(args.checkpoint, args.out, args.n, args.seed))
    except PdfsError as exc:
        print(exc.render("calibration"), file=sys.stderr)
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
