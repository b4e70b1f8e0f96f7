"""The firmware kernel outside the cmocka tests: the C validator refuses exactly what the
Python validator refuses, with the same code (host gcc build), and the Cortex-M4F build
(DSP path, run under unicorn) reproduces the test vectors bit for bit."""

from __future__ import annotations

import shutil
import struct
import subprocess

import numpy as np
import pytest

from pdfs_core.artifacts.blob import BlobError, parse_blob, seal
from pdfs_train.export import arm_check, c_check


def _reseal(data: bytes) -> bytes:
    return seal(data[:-4])


def _corruptions(blob: bytes) -> dict[str, bytes]:
    d0 = 12
    return {
        "valid": blob,
        "crc": blob[:500] + bytes([blob[500] ^ 1]) + blob[501:],
        "magic": _reseal(b"QDFP" + blob[4:]),
        "version": _reseal(blob[:4] + struct.pack("<H", 9) + blob[6:]),
        "spec": _reseal(blob[:8] + b"obs_v9".ljust(16, b"\0") + blob[24:]),
        "layers": _reseal(blob[:32] + struct.pack("<H", 2) + blob[34:]),
        "truncated": blob[:-3],
        "trailing": blob + b"\0" * 8,
        "short": blob[:40],
        "too_large": blob + bytes(20000),
        "nan_mean": _reseal(blob[: 64 + 8] + struct.pack("<f", float("nan")) + blob[64 + 12 :]),
        "zero_s_in": _reseal(blob[: 64 + 8 * d0 + 4] + struct.pack("<f", 0.0) + blob[64 + 8 * d0 + 8 :]),
        "inf_gain": _reseal(blob[:-8] + struct.pack("<f", float("inf")) + blob[-4:]),
        "flags": _reseal(blob[:52] + struct.pack("<I", 4) + blob[56:]),
    }


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_c_and_python_validators_agree(tmp_path, repo_root):
    blob = (repo_root / "models/policy.bin").read_bytes()
    exe = c_check.build_harness(tmp_path)
    empty = tmp_path / "empty.f32"
    empty.write_bytes(b"")
    for name, data in _corruptions(blob).items():
        try:
            parse_blob(data)
            expected = 0
        except BlobError as exc:
            expected = -int(exc.code)
        path = tmp_path / f"{name}.bin"
        path.write_bytes(data)
        proc = subprocess.run([str(exe), str(path), str(empty), str(tmp_path / "out.bin")], capture_output=True, text=True)
        got = 0 if proc.returncode == 0 else int(proc.stdout.strip().split(":")[1])
        assert got == expected, f"{name}: C says {got}, Python says {expected}"
        assert (expected == 0) == (name == "valid"), name


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_host_kernel_on_the_compiled_in_policy(tmp_path, repo_root):
    """policy_check '-' runs pdfs_policy_default_blob: the header compiled into the firmware."""
    import json

    from pdfs_core.artifacts import int8_reference

    exe = c_check.build_harness(tmp_path)
    parsed = parse_blob((repo_root / "models/policy.bin").read_bytes())
    doc = json.loads((repo_root / "models/vectors.json").read_text())
    obs = np.array([v["obs"] for v in doc["vectors"]], np.float32)
    actions, codes = c_check.run_kernel(exe, None, obs, parsed.params.dims)
    ref_actions, _, ref_codes = int8_reference.infer(parsed.params, obs, return_codes=True)
    assert c_check.mismatches(actions, codes, ref_actions, ref_codes) == 0


@pytest.mark.skipif(arm_check.available() is not None, reason=str(arm_check.available()))
@pytest.mark.parametrize("opt", ["-Os", "-O2"])
def test_arm_build_reproduces_shipped_vectors(shipped_dir, opt):
    result = arm_check.check_vectors(shipped_dir / "vectors.json", opt)
    print(f"ARM {opt}, {shipped_dir.name}: {result}")
    assert result["vectors"] >= 100 and result["arm_vs_ref_mismatches"] == 0
    assert result["instructions_median"] > 1000  # it ran the kernel (counts are reported, not judged here)


@pytest.mark.skipif(arm_check.available() is not None, reason=str(arm_check.available()))
def test_arm_build_reproduces_stress_vectors(stress_export):
    _, out, _ = stress_export
    result = arm_check.check_vectors(out / "vectors.json")
    assert result["arm_vs_ref_mismatches"] == 0
