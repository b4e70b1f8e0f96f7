"""onnxruntime's int8 answer is the int8 reference's on every CPU, whatever CPU runs the tests.

Without VNNI, onnxruntime's MLAS adds two u8 x s8 products in a saturating int16
(VPMADDUBSW on AVX2 / AVX-512BW; SMULL + SMLAL on arm64 without dot product), so 8-bit
weights give CPU-dependent answers; the exporter quantizes weights to 7 bits and refuses a
model over the bound (pdfs_core.artifacts.int8_bounds). The checks run natively and under
qemu-user with CPU models that lack VNNI and AVX-512 (Haswell: AVX2, the saturating kernel;
Nehalem: SSE4.2, the widening kernel), so a VNNI machine cannot hide a saturation. Each such
test reports the CPU features it ran with (in the assertion message and in the terminal
summary's "figures reported by the tests" section).

An 8-bit model of the stress checkpoint is the negative control: under Haswell it must
mismatch, which shows the emulated CPU really runs the saturating kernel.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pdfs_core.artifacts import int8_bounds, load_blob_file, ort_check
from pdfs_host.errors import PdfsError

X86 = platform.machine().lower() in ("x86_64", "amd64")
QEMU_CPUS = ("Haswell", "Nehalem")
QEMU_INPUTS = 3000
REPO_ROOT = Path(__file__).resolve().parents[2]

def _qemu() -> str:
    path = shutil.which("qemu-x86_64")
    if path is None:
        pytest.fail("qemu-x86_64 is missing: run scripts/setup.sh (it installs Debian's qemu-user)")
    return path


def _name(shipped) -> str:
    """The shipped policy's folder (models, models/tank), for the reported figures."""
    return shipped[1].parent.relative_to(REPO_ROOT).as_posix()


def _under_qemu(cpu: str, int8_onnx, blob, n: int = QEMU_INPUTS) -> dict:
    cmd = [_qemu(), "-cpu", cpu, sys.executable, "-m", "pdfs_core.artifacts.ort_check", str(int8_onnx), str(blob),
           "-n", str(n), "--json"]
    # numpy's bundled OpenBLAS picks its kernels at import from what it sees of the CPU; on an
    # AVX-512 AMD EPYC host it chose its Haswell kernels under `-cpu Nehalem` and numpy died at
    # import with SIGILL (2026-12-24; not on the AVX2-only EPYC before). Its kernels are then
    # named for the emulated model, as on such a machine; MLAS (onnxruntime's, what this checks)
    # does its own detection from the emulated cpuid.
    env = dict(os.environ, OPENBLAS_CORETYPE=cpu)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"ort_check under qemu -cpu {cpu} printed no result (exit {r.returncode}): {r.stderr[-2000:]}"
    return json.loads(lines[-1])


@pytest.fixture(scope="module")
def shipped(shipped_dir):
    """(policy_int8.onnx, policy.bin) of each shipped policy (conftest.SHIPPED_POLICIES)."""
    return shipped_dir / "policy_int8.onnx", shipped_dir / "policy.bin"


@pytest.fixture(scope="module")
def stress_8bit(tmp_path_factory, stress_ckpt):
    """(policy_int8.onnx, policy.bin) of the stress checkpoint quantized with 8-bit weights
    (what the exporter now refuses), written for the negative control."""
    pytest.importorskip("torch")
    from pdfs_core.artifacts import pack_blob
    from pdfs_train.export import calibration, onnx_export, quantize
    from pdfs_train.export.checkpoint import load_checkpoint
    from pdfs_train.seeding import np_rng

    out = tmp_path_factory.mktemp("stress_8bit")
    float_onnx = onnx_export.export_onnx(load_checkpoint(stress_ckpt))
    cal = calibration.sample_obs_v1(512, np_rng(0, "test-8bit"))
    saved = quantize.REDUCE_RANGE
    quantize.REDUCE_RANGE = False
    try:
        int8 = quantize.quantize(float_onnx, cal, quantize.QuantSettings(False, "test", len(cal)))
    finally:
        quantize.REDUCE_RANGE = saved
    (out / "policy_int8.onnx").write_bytes(int8)
    (out / "policy.bin").write_bytes(pack_blob(quantize.extract_params(int8)))
    return out / "policy_int8.onnx", out / "policy.bin"


def test_the_bound_is_the_tightest_power_of_two():
    assert 2 * int8_bounds.ACT_MAX * int8_bounds.WEIGHT_CODE_MAX == 32640 <= int8_bounds.INT16_MAX
    assert 2 * int8_bounds.ACT_MAX * 127 > int8_bounds.INT16_MAX  # full 8-bit weights can saturate


def test_check_refuses_a_weight_over_the_bound(shipped):
    params = load_blob_file(shipped[1]).params
    bounds = int8_bounds.check_ort_safe(params)
    assert all(b.ok and b.weight_code_max_abs <= 64 for b in bounds)
    params.layers[1].weight[3, 5] = 65
    with pytest.raises(PdfsError) as info:
        int8_bounds.check_ort_safe(params, "the test policy")
    text = info.value.render()
    assert "the test policy has int8 weight codes outside [-64, 64] (layer 1: 1 codes, max |w| 65)" in text
    assert "33150 > 32767" in text and "reduce_range" in text


def test_exporter_refuses_8bit_weights_whatever_the_cpu(tmp_path, stress_ckpt, monkeypatch):
    """Refused by the bound, before onnxruntime is asked: the same answer on a VNNI CPU
    (where the 8-bit model would pass the mismatch count) as on an AVX2 one."""
    pytest.importorskip("torch")
    from pdfs_train.export import pipeline, quantize

    monkeypatch.setattr(quantize, "REDUCE_RANGE", False)
    out = tmp_path / "never"
    with pytest.raises(pipeline.ExportCheckError) as info:
        pipeline.export(stress_ckpt, pipeline.ExportOptions(out_dir=out, n_parity=2000, n_calibration=256, log=lambda _l: None))
    assert "outside [-64, 64]" in info.value.message and "saturates" in info.value.message
    assert not out.exists()


def test_every_export_keeps_the_bound(stress_export):
    report, out, lines = stress_export
    assert report["weight_code_max_abs"] <= report["weight_code_bound"] == 64
    assert report["int16_pair_sum_max"] <= 32767
    assert any("max |w|" in line and "<= 64" in line for line in lines)
    params = load_blob_file(out / "policy.bin").params
    assert all(b.ok for b in int8_bounds.layer_bounds(params))


def test_shipped_model_exact_natively(shipped, summary_line):
    res = ort_check.compare(*shipped, n=20_000, seed=0)
    summary_line(f"int8 exactness, native, {_name(shipped)}: {res['mismatches']} of {res['inputs']} differ; {res['cpu_text']}")
    assert res["mismatches"] == 0, res["cpu_text"]


def test_stress_export_exact_natively(stress_export):
    _, out, _ = stress_export
    res = ort_check.compare(out / "policy_int8.onnx", out / "policy.bin", n=20_000, seed=1)
    assert res["mismatches"] == 0, res["cpu_text"]


@pytest.mark.slow
@pytest.mark.skipif(not X86, reason="qemu-x86_64 CPU models are checked from an x86-64 host")
@pytest.mark.parametrize("cpu", QEMU_CPUS)
def test_shipped_model_exact_under_qemu(shipped, cpu, summary_line):
    res = _under_qemu(cpu, *shipped)
    summary_line(f"int8 exactness, qemu-x86_64 -cpu {cpu}, {_name(shipped)}: {res['mismatches']} of {res['inputs']} differ; {res['cpu_text']}")
    feats = res["cpu"]
    assert not feats["avx512_vnni"] and not feats["avx_vnni"] and not feats["amx_int8"], res["cpu_text"]
    assert feats["avx2"] is (cpu == "Haswell"), res["cpu_text"]
    assert res["mismatches"] == 0, res["cpu_text"]


@pytest.mark.slow
@pytest.mark.skipif(not X86, reason="qemu-x86_64 CPU models are checked from an x86-64 host")
def test_stress_export_exact_under_qemu_haswell(stress_export):
    _, out, _ = stress_export
    res = _under_qemu("Haswell", out / "policy_int8.onnx", out / "policy.bin")
    assert res["mismatches"] == 0, res["cpu_text"]


@pytest.mark.slow
@pytest.mark.skipif(not X86, reason="qemu-x86_64 CPU models are checked from an x86-64 host")
def test_8bit_weights_saturate_under_qemu_haswell(stress_8bit, summary_line):
    """The negative control: the emulated Haswell runs the saturating kernel."""
    params = load_blob_file(stress_8bit[1]).params
    assert max(b.weight_code_max_abs for b in int8_bounds.layer_bounds(params)) > 64
    res = _under_qemu("Haswell", *stress_8bit)
    summary_line(f"int8 negative control (8-bit weights), qemu-x86_64 -cpu Haswell: {res['mismatches']} of {res['inputs']} differ")
    assert res["mismatches"] > 0, "an 8-bit model matched under Haswell: the saturating kernel did not run"
    assert np.isfinite(res["max_abs_diff"]) and res["max_abs_diff"] > 0


@pytest.mark.slow
@pytest.mark.skipif(not X86, reason="the arm64 check runs onnxruntime's aarch64 wheel under qemu-aarch64 from x86-64")
def test_shipped_model_exact_on_arm64_under_qemu(repo_root, shipped, summary_line):
    """scripts/check_int8_arm64.sh: Debian's arm64 python3.11 and the aarch64 wheels under
    qemu-aarch64 as cortex-a53 (no dot product: the SMULL + SMLAL int16-pair kernel) and max
    (SDOT, i8mm). Its first run downloads the sysroot (about a minute) into ~/.cache/pdfs;
    skipped only when that set-up cannot be done here (exit 2: no qemu-aarch64, no network)."""
    if shutil.which("qemu-aarch64") is None:
        pytest.fail("qemu-aarch64 is missing: run scripts/setup.sh (it installs Debian's qemu-user)")
    r = subprocess.run(["bash", str(repo_root / "scripts/check_int8_arm64.sh"), str(shipped[0]), str(shipped[1]),
                        "-n", "1000"], cwd=repo_root, capture_output=True, text=True, timeout=900)
    if r.returncode == 2:
        pytest.skip(f"the arm64 sysroot cannot be set up here: {r.stderr.strip()[-300:]}")
    lines = r.stdout.splitlines()
    for cpu_line, result in zip([ln for ln in lines if ln.startswith("aarch64")],
                                [ln for ln in lines if "vs the int8 reference" in ln]):
        summary_line(f"int8 exactness, {cpu_line.split('; MLAS')[0]}, {_name(shipped)}: {result.split(': ', 1)[1]}")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert lines.count("== qemu-aarch64 -cpu cortex-a53") == 1 and lines.count("== qemu-aarch64 -cpu max") == 1
    assert sum(" 0 of 1000 inputs differ" in ln for ln in lines) == 2, r.stdout
    assert any("asimddp no" in ln for ln in lines) and any("asimddp yes" in ln for ln in lines)


def test_the_published_ort_check_command_still_runs(shipped):
    # issue 11 published `python -m pdfs_host.artifacts.ort_check`; the code now lives in
    # pdfs_core.artifacts, and the old name runs it
    int8_onnx, blob = shipped
    r = subprocess.run([sys.executable, "-m", "pdfs_host.artifacts.ort_check", str(int8_onnx), str(blob), "-n", "200",
                        "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.splitlines()[-1])["mismatches"] == 0
