"""`models/manifest.json`: every shipped artifact with its SHA-256 and size, the spec id,
dims, the command that produced them, the provenance and the parity figures of the export.
Paths are relative to the manifest's folder; nothing time- or machine-dependent is written,
so the same export gives the same bytes."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from pdfs_core.spec import act_v1, trained_tasks

FORMAT = "pdfs-manifest-1"

KINDS = {
    "policy.onnx": "float policy, ONNX opset 17 (normalisation and clip in the graph)",
    "policy_int8.onnx": "int8 QDQ policy (onnxruntime quantize_static)",
    "policy.bin": "pdfs-policy v1 blob (what `pdfs flash` uploads)",
    "vectors.json": "test vectors of the int8 reference",
    "policy_default.h": "C header of the compiled-in policy (the same blob bytes)",
    "policy_vectors.h": "C header of the test vectors (cmocka test_policy)",
    "calibration.npy": "calibration observations (input of the export)",
    "calibration.json": "where the calibration observations came from",
}


def sha256_file(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def entry(path: Path, base: Path) -> dict:
    path = Path(path)
    return {
        "path": os.path.relpath(path.resolve(), base.resolve()).replace(os.sep, "/"),
        "kind": KINDS.get(path.name, ""),
        "sha256": sha256_file(path),
        "size": path.stat().st_size,
    }


def manifest(base: Path, files: list[Path], prov: dict, checks: dict) -> str:
    doc = {
        "format": FORMAT,
        "untrained": prov["untrained"],
        "spec_id": prov["spec_id"],
        "act_spec": act_v1.SPEC_ID,
        "dims": list(prov["dims"]),
        "command": prov["command"],
        "generator": prov["generator"],
        "checkpoint": {
            "sha256": prov["checkpoint_sha256"],
            "stage": prov["stage"],
            "seed": prov["seed"],
            "git_rev": prov["git_rev"],
        },
        "onnxruntime": {"version": prov["ort_version"], "session_optimization_level": prov["ort_opt_level"]},
        "quantization": {"per_channel": prov["per_channel"], "calibration": prov["calibration"]},
        **({"trained_tasks": trained_tasks.from_task_config(prov["config"]["task"])}
           if isinstance(prov.get("config"), dict) and "task" in prov["config"] else {}),
        "policy": {
            "hash": prov["policy_hash"],
            "crc32": prov["blob_crc32"],
            "payload_sha256": prov["payload_sha256"],
        },
        "checks": checks,
        "artifacts": [entry(f, base) for f in files],
    }
    return json.dumps(doc, indent=2, sort_keys=False) + "\n"
