"""The firmware's policy kernel built for the host and run on observations.

Compiles firmware/src/core/policy.c + crc.c with the harness
firmware/tools/policy_check/policy_check.c (host gcc, the same -std=c11 -Wall -Wextra
-Werror as the firmware envs), then runs it on a blob and a batch of raw observations and
returns its actions and per-layer codes for comparison with the NumPy reference.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from pdfs_core.errors import PdfsError

SOURCES = ("firmware/tools/policy_check/policy_check.c", "firmware/src/core/policy.c", "firmware/src/core/crc.c")
CFLAGS = ("-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-DPDFS_TARGET_HOST=1")


def repo_root() -> Path:
    """The checkout holding firmware/ (pdfs is installed editable from it)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "firmware/src/core/policy.c").is_file():
            return parent
    raise PdfsError(
        "the firmware sources (firmware/src/core/policy.c) are not next to this installation",
        hint="run pdfs export from a checkout installed with `pip install -e .`",
    )


def compiler() -> str:
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise PdfsError(f"C compiler '{cc}' not found; the C-vs-reference check needs it", hint="apt-get install gcc (or set CC)")
    return cc


def build_harness(build_dir: Path, default_header: Path | None = None) -> Path:
    """Builds the harness; default_header: the generated policy header to compile in
    instead of firmware/src/generated/policy_default.h (the export checks its new one)."""
    root = repo_root()
    exe = Path(build_dir) / "policy_check"
    extra = [f'-DPDFS_POLICY_DEFAULT_HEADER="{Path(default_header).resolve()}"'] if default_header else []
    cmd = [
        compiler(), *CFLAGS, *extra, "-I", str(root / "firmware/include"),
        *(str(root / s) for s in SOURCES), "-lm", "-o", str(exe),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise PdfsError(
            "building the policy kernel for the host failed:\n" + proc.stderr.strip(),
            hint="fix firmware/src/core/policy.c (or the generated header it includes)",
        )
    return exe


def run_kernel(exe: Path, blob: bytes | None, obs: np.ndarray, dims) -> tuple[np.ndarray, list[np.ndarray]]:
    """(actions [N, dims_L] float32, per-layer codes) from the C kernel on blob, or on the
    compiled-in default policy when blob is None."""
    obs = np.ascontiguousarray(obs, dtype="<f4")
    n_codes = sum(dims[1:])
    row = np.dtype([("action", "<f4", (dims[-1],)), ("codes", "i1", (n_codes,))])
    with tempfile.TemporaryDirectory(prefix="pdfs-ccheck-") as tmp:
        blob_path, obs_path, out_path = Path(tmp, "policy.bin"), Path(tmp, "obs.f32"), Path(tmp, "out.bin")
        if blob is not None:
            blob_path.write_bytes(blob)
        obs_path.write_bytes(obs.tobytes())
        proc = subprocess.run([str(exe), str(blob_path) if blob is not None else "-", str(obs_path), str(out_path)], capture_output=True, text=True)
        if proc.returncode == 3:
            raise PdfsError(f"the C kernel refused the blob ({proc.stdout.strip()})", hint="the Python and C validators disagree: a bug")
        if proc.returncode != 0:
            raise PdfsError(f"the C kernel harness failed: {proc.stderr.strip() or proc.returncode}")
        out = np.frombuffer(out_path.read_bytes(), dtype=row)
    if len(out) != len(obs):
        raise PdfsError(f"the C kernel returned {len(out)} rows for {len(obs)} observations")
    codes, start = [], 0
    for width in dims[1:]:
        codes.append(out["codes"][:, start : start + width].astype(np.int32))
        start += width
    return out["action"].astype(np.float32), codes


def mismatches(actions_a, codes_a, actions_b, codes_b) -> int:
    """Rows where any action differs in its bits or any code differs."""
    bad = (actions_a.view(np.uint32) != actions_b.view(np.uint32)).any(axis=1)
    for ca, cb in zip(codes_a, codes_b):
        bad |= (ca != cb).any(axis=1)
    return int(bad.sum())
