"""The whole export, as `pdfs export CHECKPOINT --out DIR` runs it (docs/export.md).

checkpoint --(torch.onnx.export)--> policy.onnx        check: torch vs onnxruntime, max |diff|
           --(quantize_static)----> policy_int8.onnx   (per-tensor and per-channel tried)
           --(extract, pack)------> policy.bin         check: NumPy int8 reference (on the
                                                         parsed blob) vs onnxruntime, 0 mismatches
           --(reference)----------> vectors            check: C kernel (host gcc) vs reference
           --> policy_default.h, policy_vectors.h, manifest.json

Every check runs on the same parity inputs (default 100,000, drawn from the documented
obs_v1 distribution plus wide rows); the C kernel also runs on the test vectors through the
freshly generated header. Nothing is written to the output folder unless every check
passes; a failed check raises `ExportCheckError` carrying the report.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from pdfs_core.artifacts import int8_bounds, int8_reference
from pdfs_core.artifacts.blob import pack_blob, parse_blob
from pdfs_core.errors import PdfsError
from pdfs_train.export import EXPORTER_NAME, EXPORTER_VERSION, c_check, calibration, cheader, manifest, onnx_export
from pdfs_train.export import quantize as quant
from pdfs_train.export import vectors as vec

DEFAULT_VECTORS = 128
DEFAULT_PARITY = 100_000
DEFAULT_CALIBRATION = 4096
OTHER_OPT_LEVELS = ("ORT_ENABLE_EXTENDED", "ORT_ENABLE_BASIC", "ORT_DISABLE_ALL")


class ExportCheckError(PdfsError):
    """A parity check failed; `report` holds every figure measured so far."""

    def __init__(self, message: str, report: dict, hint: str):
        super().__init__(message, hint=hint)
        self.report = report


@dataclass
class ExportOptions:
    out_dir: Path
    header: Path | None = None
    """where policy_default.h goes (e.g. firmware/src/generated/policy_default.h) instead of
    out_dir: the header is written to one place, so that it is committed once"""
    vectors_header: Path | None = None
    """where to write the C test vectors (e.g. firmware/test/vectors/policy_vectors.h)"""
    n_vectors: int = DEFAULT_VECTORS
    n_parity: int = DEFAULT_PARITY
    per_channel: str = "auto"
    """"auto" (the lower mean |int8 - float| action error wins), "on" or "off\""""
    calibration: Path | None = None
    """a .npy of raw observations [N, 12]; default: rollouts or the documented distribution"""
    n_calibration: int = DEFAULT_CALIBRATION
    seed: int = 0
    """seeds the calibration, parity and vector draws (pdfs_train.seeding)"""
    command: str = "pdfs export"
    log: Callable[[str], None] = field(default=lambda line: print(line, file=sys.stderr))


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _write(path: Path, data: bytes) -> None:
    """Atomic replace (a reader never sees half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _check_options(opts: ExportOptions) -> None:
    if opts.n_vectors < 1 or opts.n_vectors > 100_000:
        raise PdfsError(f"--vectors {opts.n_vectors} is outside 1..100000", hint="128 is the default")
    if opts.n_parity < 1000:
        raise PdfsError(f"parity input count {opts.n_parity} is below 1000", hint="the contract asks for >= 100000")
    if opts.per_channel not in ("auto", "on", "off"):
        raise PdfsError(f"--per-channel {opts.per_channel!r} is not auto, on or off")


def export(checkpoint_path, opts: ExportOptions) -> dict:
    """Runs the export; returns the report (also written into manifest.json)."""
    from pdfs_train.export.checkpoint import load_checkpoint
    from pdfs_train.seeding import np_rng

    _check_options(opts)
    quant.check_ort_version()
    log = opts.log
    ck = load_checkpoint(checkpoint_path)
    log(f"checkpoint: {checkpoint_path} (sha256 {ck.sha256[:16]}, stage {ck.stage}{', UNTRAINED' if ck.untrained else ''})")
    report: dict = {
        "checkpoint_sha256": ck.sha256,
        "untrained": ck.untrained,
        "onnxruntime": quant.ORT_VERSION,
        "ort_opt_level": quant.ORT_OPT_LEVEL_NAME,
    }

    # 1. torch -> ONNX
    float_onnx = onnx_export.export_onnx(ck)
    task = ck.config.get("task") if isinstance(ck.config, dict) else None
    obs, inside = calibration.parity_observations(opts.n_parity, np_rng(opts.seed, "export-parity"),
                                                  calibration.task_ranges(task))
    float_sess = quant.session(float_onnx)
    float_out = quant.run(float_sess, obs)
    torch_out = onnx_export.torch_actions(ck, obs)
    absdiff = np.abs(float_out.astype(np.float64) - torch_out)
    diff = float(absdiff.max())
    ulps = float((absdiff / onnx_export.parity_scale(ck, obs)).max())
    tol = onnx_export.ONNX_VS_TORCH_ULPS
    report.update(
        parity_inputs=len(obs),
        onnx_vs_torch_max_abs=diff,
        onnx_vs_torch_max_ulps=round(ulps, 3),
        onnx_vs_torch_tolerance_ulps=tol,
    )
    log(f"onnx vs torch: {len(obs)} inputs, max |diff| {diff:.3g}, {ulps:.2f} roundoff units of the last "
        f"layer's terms (tolerance {tol:g})")
    if not ulps <= tol:
        raise ExportCheckError(
            f"policy.onnx differs from the torch policy by {diff:.3g}, {ulps:.3g} float32 roundoff units of the "
            f"last layer's terms (tolerance {tol:g}; docs/export.md)",
            report,
            hint="the ONNX export is wrong for this checkpoint; report it with the checkpoint attached",
        )

    # 2. calibration and quantization
    cal, cal_source = calibration.calibration_observations(
        lambda o: quant.run(float_sess, o), opts.n_calibration, opts.seed, npy=opts.calibration, task=task
    )
    log(f"calibration: {cal_source}")
    # the int8 checks run on the parity inputs plus the calibration observations (policy
    # rollouts: the distribution the board will see); the int8-vs-float error is measured on
    # the in-distribution parity rows and the calibration rows
    check_obs = np.concatenate([obs, cal]).astype(np.float32)
    in_eval = np.concatenate([inside, np.ones(len(cal), dtype=bool)])
    is_cal = np.concatenate([np.zeros(len(obs), dtype=bool), np.ones(len(cal), dtype=bool)])
    float_check = np.concatenate([float_out, quant.run(float_sess, cal)])
    choices = {"auto": (False, True), "on": (True,), "off": (False,)}[opts.per_channel]
    candidates = []
    for per_channel in choices:
        settings = quant.QuantSettings(per_channel, cal_source, len(cal))
        int8_onnx = quant.quantize(float_onnx, cal, settings)
        blob = pack_blob(quant.extract_params(int8_onnx))
        parsed = parse_blob(blob)
        name = "per-channel" if per_channel else "per-tensor"
        try:  # no weight code may saturate onnxruntime's int16-pair kernels on any CPU
            int8_bounds.check_ort_safe(parsed.params, f"the int8 policy ({name} weights)")
        except PdfsError as exc:
            raise ExportCheckError(exc.message, report, hint=exc.hint) from None
        ort_out = quant.run(quant.session(int8_onnx), check_obs)
        ref_out = int8_reference.infer(parsed.params, check_obs)
        bad = int((ort_out.view(np.uint32) != ref_out.view(np.uint32)).any(axis=1).sum())
        err_all = np.abs(ref_out - float_check)
        err, err_cal = err_all[in_eval], err_all[is_cal]
        log(
            f"int8 ({name}): reference vs onnxruntime {quant.ORT_OPT_LEVEL_NAME}: {len(check_obs)} inputs, {bad} mismatches; "
            f"|int8 - float| action max {err.max():.4g}, mean {err.mean():.3g} "
            f"(calibration rows: max {err_cal.max():.4g}, mean {err_cal.mean():.3g})"
        )
        candidates.append((float(err.mean()), per_channel, int8_onnx, blob, parsed, bad, float(err.max()), ort_out, err_cal))
    candidates.sort(key=lambda c: (c[0], c[1]))
    mean_err, per_channel, int8_onnx, blob, parsed, bad, max_err, ort_out, err_cal = candidates[0]
    bounds = int8_bounds.layer_bounds(parsed.params)
    report.update(
        weight_code_max_abs=max(b.weight_code_max_abs for b in bounds),
        weight_code_bound=int8_bounds.WEIGHT_CODE_MAX,
        int16_pair_sum_max=max(b.pair_bound for b in bounds),
        per_channel=per_channel,
        per_channel_choice=opts.per_channel,
        int8_ref_vs_ort_inputs=len(check_obs),
        int8_ref_vs_ort_mismatches=bad,
        int8_vs_float_action_max_abs=max_err,
        int8_vs_float_action_mean_abs=mean_err,
        int8_vs_float_inputs=int(in_eval.sum()),
        int8_vs_float_action_max_abs_calibration=float(err_cal.max()),
        int8_vs_float_action_mean_abs_calibration=float(err_cal.mean()),
        calibration=cal_source,
        calibration_count=len(cal),
    )
    if len(candidates) > 1:
        report["int8_vs_float_action_mean_abs_by_mode"] = {
            ("per-channel" if c[1] else "per-tensor"): c[0] for c in sorted(candidates, key=lambda c: c[1])
        }
    # how much the pinning matters: the same reference against other optimization levels
    by_level = {}
    for level in OTHER_OPT_LEVELS:
        options = quant.ort.SessionOptions()
        options.graph_optimization_level = getattr(quant.ort.GraphOptimizationLevel, level)
        options.intra_op_num_threads = 1
        sess = quant.ort.InferenceSession(int8_onnx, options, providers=["CPUExecutionProvider"])
        other = quant.run(sess, check_obs)
        by_level[level] = int((other.view(np.uint32) != ort_out.view(np.uint32)).any(axis=1).sum())
    report["ort_other_levels_vs_pinned_mismatches"] = by_level
    log("onnxruntime at other optimization levels vs the pinned one: " + ", ".join(f"{k} {v}" for k, v in by_level.items()))
    log(
        f"int8 weight codes: max |w| {report['weight_code_max_abs']} <= {int8_bounds.WEIGHT_CODE_MAX}, so an int16 pair sum "
        f"stays within {report['int16_pair_sum_max']} <= {int8_bounds.INT16_MAX} (exact on CPUs with and without VNNI)"
    )
    if bad:
        raise ExportCheckError(
            f"the int8 reference differs from onnxruntime on {bad} of {len(check_obs)} inputs",
            report,
            hint=f"onnxruntime must be {quant.PINNED_ORT_VERSION} at {quant.ORT_OPT_LEVEL_NAME}; otherwise report it",
        )

    # 3. vectors, headers
    vin = vec.vector_inputs(parsed, opts.n_vectors, np_rng(opts.seed, "export-vectors"), pool=cal)
    doc = vec.make_vectors(parsed, vin)
    prov = {
        "untrained": ck.untrained,
        "generator": f"{EXPORTER_NAME} {EXPORTER_VERSION} (pdfs export)",
        "command": opts.command,
        "checkpoint_sha256": ck.sha256,
        "stage": ck.stage,
        "seed": ck.seed,
        "git_rev": ck.git_rev,
        "onnx_sha256": _sha(float_onnx),
        "int8_onnx_sha256": _sha(int8_onnx),
        "payload_sha256": parsed.payload_sha256,
        "blob_size": len(blob),
        "blob_crc32": f"0x{parsed.crc32:08X}",
        "policy_hash": parsed.policy_hash.hex(),
        "ort_version": quant.ORT_VERSION,
        "ort_opt_level": quant.ORT_OPT_LEVEL_NAME,
        "per_channel": per_channel,
        "calibration": cal_source,
        "spec_id": ck.spec_id,
        "dims": list(parsed.params.dims),
        "config": ck.config,
    }
    header_text = cheader.policy_header(parsed, blob, prov)
    vectors_header_text = vec.vectors_c_header(doc, blob, cheader.provenance_lines(prov))
    if cheader.header_blob(header_text) != blob:
        raise ExportCheckError("the generated C header does not hold the blob bytes", report, hint="a bug in cheader.py")

    # 4. the C kernel (host build) against the reference, through the new header
    with tempfile.TemporaryDirectory(prefix="pdfs-export-") as tmp:
        staged_header = Path(tmp) / "policy_default.h"
        staged_header.write_text(header_text)
        exe = c_check.build_harness(Path(tmp), default_header=staged_header)
        ref_codes = [np.array([v["codes"][l] for v in doc["vectors"]], dtype=np.int32) for l in range(len(parsed.params.layers))]
        ref_actions = np.array([v["action"] for v in doc["vectors"]], dtype=np.float32)
        c_actions, c_codes = c_check.run_kernel(exe, None, vin, parsed.params.dims)
        c_bad = c_check.mismatches(c_actions, c_codes, ref_actions, ref_codes)
        bulk_actions, bulk_codes = c_check.run_kernel(exe, blob, check_obs, parsed.params.dims)
        ref_bulk, _, ref_bulk_codes = int8_reference.infer(parsed.params, check_obs, return_codes=True)
        c_bulk_bad = c_check.mismatches(bulk_actions, bulk_codes, ref_bulk, ref_bulk_codes)
    report.update(vectors=len(vin), c_vs_ref_mismatches=c_bad, c_vs_ref_bulk_inputs=len(check_obs), c_vs_ref_bulk_mismatches=c_bulk_bad)
    log(f"C kernel (host gcc, compiled-in header) vs reference: {len(vin)} vectors, {c_bad} mismatches")
    log(f"C kernel (host gcc, policy.bin) vs reference: {len(check_obs)} inputs, {c_bulk_bad} mismatches")
    if c_bad or c_bulk_bad:
        raise ExportCheckError(
            f"the C kernel differs from the int8 reference on {c_bad} vectors and {c_bulk_bad} parity inputs",
            report,
            hint="firmware/src/core/policy.c does not follow contracts.md 6; fix it before shipping",
        )

    # 5. write (only now: every check passed)
    out = Path(opts.out_dir)
    files = {
        out / "policy.onnx": float_onnx,
        out / "policy_int8.onnx": int8_onnx,
        out / "policy.bin": blob,
        out / "vectors.json": vec.vectors_json(doc).encode(),
        Path(opts.header) if opts.header is not None else out / "policy_default.h": header_text.encode(),
    }
    if opts.vectors_header is not None:
        files[Path(opts.vectors_header)] = vectors_header_text.encode()
    for path, data in files.items():
        _write(path, data)
    report.update(
        policy_hash=parsed.policy_hash.hex(),
        blob_crc32=f"0x{parsed.crc32:08X}",
        blob_size=len(blob),
        out_dir=str(out),
    )
    checks = {k: report[k] for k in (
        "parity_inputs", "onnx_vs_torch_max_abs", "onnx_vs_torch_max_ulps", "onnx_vs_torch_tolerance_ulps",
        "int8_ref_vs_ort_inputs",
        "int8_ref_vs_ort_mismatches", "int8_vs_float_action_max_abs", "int8_vs_float_action_mean_abs",
        "int8_vs_float_inputs", "int8_vs_float_action_max_abs_calibration", "int8_vs_float_action_mean_abs_calibration",
        "calibration_count", "vectors", "c_vs_ref_mismatches", "c_vs_ref_bulk_inputs", "c_vs_ref_bulk_mismatches",
        "ort_other_levels_vs_pinned_mismatches", "weight_code_max_abs", "weight_code_bound", "int16_pair_sum_max",
    )}
    inputs = []  # the calibration file (and its description) is listed, not rewritten
    if opts.calibration is not None:
        inputs = [p for p in (Path(opts.calibration), Path(opts.calibration).with_suffix(".json")) if p.is_file()]
    _write(out / "manifest.json", manifest.manifest(out, list(files) + inputs, prov, checks).encode())
    log(f"wrote {len(files) + 1} files to {out}" + (" (UNTRAINED policy)" if ck.untrained else ""))
    return report


def command_line(argv) -> str:
    return shlex.join(["pdfs", "export", *argv])
