"""`pdfs export` end to end: every check's figure reported, nothing written unless every
check passes, bad input refused, and the same checkpoint exported twice gives
byte-identical artifacts (the shipped models/ included)."""

from __future__ import annotations

import json
import shlex
from types import SimpleNamespace

import numpy as np
import pytest

from pdfs_host.errors import PdfsError

torch = pytest.importorskip("torch")

from pdfs_host import cli  # noqa: E402
from pdfs_host.commands.export import command as export_command  # noqa: E402
from pdfs_train.export import onnx_export, pipeline  # noqa: E402

ARTIFACTS = ("policy.onnx", "policy_int8.onnx", "policy.bin", "vectors.json", "policy_default.h", "manifest.json")


def _files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_report_and_artifacts(stress_export):
    report, out, lines = stress_export
    for key in ("vectors", "onnx_vs_torch_max_abs", "int8_ref_vs_ort_mismatches", "c_vs_ref_mismatches", "int8_vs_float_action_max_abs"):
        assert key in report
    assert report["int8_ref_vs_ort_mismatches"] == 0 and report["int8_ref_vs_ort_inputs"] >= 100_000
    assert report["c_vs_ref_mismatches"] == 0 and report["c_vs_ref_bulk_mismatches"] == 0
    assert report["c_vs_ref_bulk_inputs"] >= 100_000 and report["vectors"] == 128
    assert report["onnx_vs_torch_max_ulps"] <= onnx_export.ONNX_VS_TORCH_ULPS
    assert "rollouts on the reference plant" in report["calibration"] and report["calibration_count"] == 512
    assert set(ARTIFACTS) <= set(_files(out))
    # each step printed its number of inputs and mismatches
    assert any("onnx vs torch: 100000 inputs" in line for line in lines)
    assert any("reference vs onnxruntime" in line and " 0 mismatches" in line for line in lines)
    assert any("C kernel" in line and "128 vectors, 0 mismatches" in line for line in lines)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["untrained"] is False and manifest["checks"]["c_vs_ref_mismatches"] == 0


def test_export_twice_is_byte_identical(tmp_path, untrained_ckpt):
    outs = []
    for name in ("a", "b"):
        out = tmp_path / "same"  # the same command both times, so the manifests match too
        opts = pipeline.ExportOptions(out_dir=out, n_calibration=256, n_parity=5000, command="pdfs export X", log=lambda _l: None)
        pipeline.export(untrained_ckpt, opts)
        outs.append(_files(out))
        (tmp_path / name).mkdir()
        for fname, data in outs[-1].items():
            (tmp_path / name / fname).write_bytes(data)
    assert outs[0] == outs[1]


def test_shipped_models_are_reproduced(tmp_path, repo_root, shipped_dir):
    """Re-running the command in each shipped policy's manifest.json (models/, models/tank/)
    gives the shipped bytes (headers and vectors up to date, nothing hand-edited)."""
    manifest = json.loads((shipped_dir / "manifest.json").read_text())
    argv = shlex.split(manifest["command"])[2:]
    args = SimpleNamespace(**export_command.make_context("export", argv).params)   # as `pdfs export` parses it
    if args.calibration:  # the calibration input at the same place relative to the output
        for src in (repo_root / args.calibration, (repo_root / args.calibration).with_suffix(".json")):
            (tmp_path / src.relative_to(repo_root)).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / src.relative_to(repo_root)).write_bytes(src.read_bytes())
    opts = pipeline.ExportOptions(
        out_dir=tmp_path / args.out, n_vectors=args.vectors, per_channel=args.per_channel, seed=args.seed,
        n_parity=args.parity_inputs, command=manifest["command"], log=lambda _l: None,
        calibration=tmp_path / args.calibration if args.calibration else None,
        header=tmp_path / args.header if args.header else None,     # same places relative to the repository
        vectors_header=tmp_path / args.vectors_header if args.vectors_header else None,
    )
    pipeline.export(repo_root / args.checkpoint, opts)
    for name in ARTIFACTS:
        if name == "manifest.json" or (name == "policy_default.h" and args.header):
            continue  # the header is written to --header only, and compared there below
        assert (tmp_path / args.out / name).read_bytes() == (repo_root / args.out / name).read_bytes(), name
    # The manifest records two figures of torch's own float kernels, whose rounding differs
    # between CPUs (max |diff| 1.19e-6 on an AVX-512 Xeon, 1.43e-6 on an AVX2 EPYC for the same
    # checkpoint): those are compared against the tolerance, every other byte exactly.
    # (The onnxruntime float figures and the calibration were bit-identical on both CPUs.)
    made, shipped = (json.loads((root / args.out / "manifest.json").read_text()) for root in (tmp_path, repo_root))
    for doc in (made, shipped):
        assert doc["checks"].pop("onnx_vs_torch_max_ulps") <= onnx_export.ONNX_VS_TORCH_ULPS
        assert doc["checks"].pop("onnx_vs_torch_max_abs") < 1e-4
    assert made == shipped
    for path in (args.header, args.vectors_header):
        if path:
            assert (tmp_path / path).read_bytes() == (repo_root / path).read_bytes(), path


def test_cli_json(tmp_path, untrained_ckpt, capsys):
    npy = tmp_path / "cal.npy"
    from pdfs_train.export.calibration import sample_obs_v1

    np.save(npy, sample_obs_v1(300, np.random.default_rng(0)))
    rc = cli.main(["export", str(untrained_ckpt), "--out", str(tmp_path / "o"), "--json", "--vectors", "40",
                   "--calibration", str(npy), "--parity-inputs", "2000", "--per-channel", "off"])
    captured = capsys.readouterr()
    assert rc == 0
    doc = json.loads(captured.out)
    assert doc["ok"] is True and doc["vectors"] == 40 and doc["per_channel"] is False
    for key in ("onnx_vs_torch_max_abs", "onnx_vs_torch_max_ulps", "int8_ref_vs_ort_mismatches", "c_vs_ref_mismatches",
                "int8_vs_float_action_max_abs"):
        assert key in doc
    assert doc["calibration"].startswith("file cal.npy (300 rows)")
    assert "mismatches" in captured.err  # progress on stderr
    assert len(json.loads((tmp_path / "o/vectors.json").read_text())["vectors"]) == 40


def test_failed_check_writes_nothing(tmp_path, untrained_ckpt, monkeypatch):
    monkeypatch.setattr(onnx_export, "ONNX_VS_TORCH_ULPS", -1.0)  # no export can pass this
    out = tmp_path / "never"
    with pytest.raises(pipeline.ExportCheckError) as info:
        pipeline.export(untrained_ckpt, pipeline.ExportOptions(out_dir=out, n_parity=2000, log=lambda _l: None))
    assert "differs from the torch policy" in info.value.message
    assert info.value.report["onnx_vs_torch_max_abs"] >= 0
    assert not out.exists()


def test_bad_inputs_refused(tmp_path, untrained_ckpt, capsys):
    rc = cli.main(["export", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "o")])
    assert rc == 1 and "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((10, 11), np.float32))
    with pytest.raises(PdfsError, match=r"shape \[10, 11\]"):
        pipeline.export(untrained_ckpt, pipeline.ExportOptions(out_dir=tmp_path / "o", calibration=bad, log=lambda _l: None))
    nan = tmp_path / "nan.npy"
    np.save(nan, np.full((10, 12), np.nan, np.float32))
    with pytest.raises(PdfsError, match="NaN"):
        pipeline.export(untrained_ckpt, pipeline.ExportOptions(out_dir=tmp_path / "o", calibration=nan, log=lambda _l: None))
    with pytest.raises(PdfsError, match="--vectors 0"):
        pipeline.export(untrained_ckpt, pipeline.ExportOptions(out_dir=tmp_path / "o", n_vectors=0, log=lambda _l: None))
    assert not (tmp_path / "o").exists()


def test_training_normalisation_must_match_deployment(tmp_path):
    from pdfs_train.export.checkpoint import build_actor, build_critic, load_checkpoint, save_checkpoint

    rms = {"mean": np.zeros(12), "var": np.ones(12), "count": 1.0}
    for ppo, words in (({"clip_obs": 5.0}, "clip_obs = 5.0"), ({"norm_obs": False}, "norm_obs = false")):
        path = save_checkpoint(tmp_path / "c.pt", build_actor(), torch.zeros(3), build_critic(), rms,
                               {"ppo": ppo}, seed=0, stage="x", git_rev="x")
        with pytest.raises(PdfsError, match=words):
            onnx_export.export_onnx(load_checkpoint(path))
