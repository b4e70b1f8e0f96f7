"""Is onnxruntime's int8 answer exact on this CPU? The int8 model (`policy_int8.onnx`) under
onnxruntime against the int8 reference of its blob (`policy.bin`, the board's arithmetic),
on seeded random observations, with the CPU's int8 features beside the answer.

`pdfs doctor` runs it on the shipped model; tests/export runs it natively and under
`qemu-x86_64 -cpu Haswell` (a CPU without VNNI or AVX-512, whatever CPU the tests run on):

    python -m pdfs_core.artifacts.ort_check models/policy_int8.onnx models/policy.bin -n 3000 --json

The sessions are the exporter's: `ORT_ENABLE_ALL` (DQ -> Gemm -> Q fused into QGemm, the
arithmetic of contracts.md 6) and one thread. onnxruntime is a host dependency.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from pdfs_core import cpu_features
from pdfs_core.artifacts import int8_reference
from pdfs_core.artifacts.blob import load_blob_file
from pdfs_core.errors import PdfsError

ORT_OPT_LEVEL_NAME = "ORT_ENABLE_ALL"
INPUT_NAME = "obs"
OBS_LOW, OBS_HIGH = -1.5, 1.5
"""raw features drawn uniformly in [-1.5, 1.5]^12: mostly inside each feature's range, and far
enough outside for t_left and p_cyc that the first layer saturates somewhere"""


def session(model):
    """An onnxruntime CPU session at ORT_OPT_LEVEL_NAME with one thread (model: bytes or path)."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.graph_optimization_level = getattr(ort.GraphOptimizationLevel, ORT_OPT_LEVEL_NAME)
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    source = model if isinstance(model, bytes) else str(model)
    return ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])


def run(sess, obs: np.ndarray, chunk: int = 16384) -> np.ndarray:
    outs = [sess.run(None, {INPUT_NAME: np.ascontiguousarray(obs[i : i + chunk], dtype=np.float32)})[0]
            for i in range(0, len(obs), chunk)]
    return np.concatenate(outs)


def compare(int8_onnx, blob, n: int = 20_000, seed: int = 0) -> dict:
    """{"inputs", "mismatches" (rows whose action bits differ), "max_abs_diff", "cpu",
    "onnxruntime"} for the int8 model against the reference of the blob (a path or bytes)."""
    import onnxruntime as ort

    from pdfs_core.artifacts.blob import parse_blob

    parsed = parse_blob(blob) if isinstance(blob, bytes) else load_blob_file(blob)
    rng = np.random.default_rng(seed)
    obs = rng.uniform(OBS_LOW, OBS_HIGH, size=(n, parsed.params.dims[0])).astype(np.float32)
    try:
        ort_out = run(session(int8_onnx), obs)
    except Exception as exc:  # onnxruntime raises its own exception types for unreadable models
        raise PdfsError(f"onnxruntime cannot run {int8_onnx}: {exc}", hint="pass the policy_int8.onnx written by `pdfs export`") from None
    ref = int8_reference.infer(parsed.params, obs)
    if ort_out.shape != ref.shape:
        raise PdfsError(f"{int8_onnx} gives actions of shape {list(ort_out.shape)}, the blob {list(ref.shape)}",
                        hint="the int8 model and the blob come from different exports")
    rows = (ort_out.view(np.uint32) != ref.view(np.uint32)).any(axis=1)
    return {
        "inputs": n,
        "seed": seed,
        "mismatches": int(rows.sum()),
        "max_abs_diff": float(np.abs(ort_out - ref).max()),
        "onnxruntime": ort.__version__,
        "ort_opt_level": ORT_OPT_LEVEL_NAME,
        "cpu": cpu_features.int8_features(),
        "cpu_text": cpu_features.describe(),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pdfs_core.artifacts.ort_check", description=__doc__.split("\n\n")[0])
    parser.add_argument("int8_onnx", type=Path)
    parser.add_argument("blob", type=Path)
    parser.add_argument("-n", type=int, default=20_000, help="random observations (default 20000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        res = compare(args.int8_onnx, args.blob, args.n, args.seed)
    except PdfsError as exc:
        print(exc.render("ort_check"), file=sys.stderr)
        return exc.exit_code
    if args.json:
        print(json.dumps(res, sort_keys=True))
    else:
        print(f"{res['cpu_text']}\nonnxruntime {res['onnxruntime']} ({ORT_OPT_LEVEL_NAME}) vs the int8 reference: "
              f"{res['mismatches']} of {res['inputs']} inputs differ (max |diff| {res['max_abs_diff']:.3g})")
    return 0 if res["mismatches"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
