"""The shipped artifacts agree with each other (torch-free), for each shipped policy (the
default in models/, the whole-tank policy in models/tank/): the manifest's hashes, the C
headers hold exactly its policy.bin, the vectors were made from it, the NumPy reference
reproduces them, and the untrained placeholder is marked as such everywhere."""

from __future__ import annotations

import hashlib
import json
import re
import shlex

import numpy as np
import onnx
import pytest

from pdfs_core.artifacts import int8_reference, parse_blob
from pdfs_train.export.cheader import header_blob


@pytest.fixture(scope="module")
def models(shipped_dir):
    return shipped_dir


def _export_option(manifest: dict, name: str) -> str | None:
    """The value of `--name` in the manifest's export command (None if it was not given)."""
    argv = shlex.split(manifest["command"])
    return argv[argv.index(name) + 1] if name in argv else None


@pytest.fixture(scope="module")
def headers(repo_root, models, manifest):
    """(the policy's C header, its vectors header or None): where its export wrote them (the
    default policy's into the firmware, where the firmware reads them; another beside it)."""
    header = _export_option(manifest, "--header")
    vectors = _export_option(manifest, "--vectors-header")
    return (repo_root / header if header else models / "policy_default.h"), (repo_root / vectors if vectors else None)


@pytest.fixture(scope="module")
def manifest(models):
    return json.loads((models / "manifest.json").read_text())


def c_array_bytes(text: str, name: str) -> bytes:
    start = text.index("{", text.index(name + "[")) + 1
    end = text.index("};", start)
    return bytes(int(t, 16) for t in text[start:end].replace("\n", " ").split(",") if t.strip())


def test_manifest_hashes_match_files(models, manifest):
    assert manifest["format"] == "pdfs-manifest-1"
    assert manifest["spec_id"] == "obs_v1" and manifest["dims"] == [12, 64, 64, 3]
    names = set()
    for item in manifest["artifacts"]:
        path = (models / item["path"]).resolve()
        data = path.read_bytes()
        assert hashlib.sha256(data).hexdigest() == item["sha256"], item["path"]
        assert len(data) == item["size"], item["path"]
        names.add(path.name)
    assert {"policy.onnx", "policy_int8.onnx", "policy.bin", "vectors.json", "policy_default.h"} <= names
    assert manifest["command"].startswith("pdfs export ")
    checks = manifest["checks"]
    assert checks["int8_ref_vs_ort_mismatches"] == 0 and checks["c_vs_ref_mismatches"] == 0
    assert checks["parity_inputs"] >= 100_000


def test_the_default_policy_is_the_firmwares(repo_root, manifest, models):
    if models != repo_root / "models":
        pytest.skip("not the default policy")
    assert _export_option(manifest, "--header") == "firmware/src/generated/policy_default.h"
    assert _export_option(manifest, "--vectors-header") == "firmware/test/vectors/policy_vectors.h"
    assert not (models / "policy_default.h").exists()  # committed once, where the firmware reads it


def test_headers_hold_the_blob(models, headers):
    blob = (models / "policy.bin").read_bytes()
    parsed = parse_blob(blob)
    header, vectors_header = headers
    text = header.read_text()
    assert header_blob(text) == blob, f"{header} is stale: re-run the export in {models / 'manifest.json'}"
    assert f'#define PDFS_POLICY_DEFAULT_HASH "{parsed.policy_hash.hex()}"' in text
    assert f"#define PDFS_POLICY_DEFAULT_CRC32 0x{parsed.crc32:08X}u" in text
    assert "__attribute__((aligned(4)))" in text
    assert hashlib.sha256((models / "policy.onnx").read_bytes()).hexdigest() in text
    assert parsed.payload_sha256 in text
    if vectors_header is not None:
        assert c_array_bytes(vectors_header.read_text(), "pdfs_vectors_blob") == blob


def test_vectors_reproduced_by_the_reference(models):
    blob = (models / "policy.bin").read_bytes()
    parsed = parse_blob(blob)
    doc = json.loads((models / "vectors.json").read_text())
    assert doc["policy_hash"] == parsed.policy_hash.hex() and doc["policy_crc32"] == f"0x{parsed.crc32:08X}"
    obs = np.array([v["obs"] for v in doc["vectors"]], dtype=np.float32)
    action, zq, codes = int8_reference.infer(parsed.params, obs, return_codes=True)
    assert np.array_equal(action.view(np.uint32), np.array([v["action"] for v in doc["vectors"]], np.float32).view(np.uint32))
    for layer in range(3):
        assert np.array_equal(codes[layer], np.array([v["codes"][layer] for v in doc["vectors"]]))
    assert np.array_equal(zq, np.array([v["zq"] for v in doc["vectors"]]))
    assert doc["count"] == len(obs) >= 100


def test_int8_model_records_pinned_runtime(models):
    meta = {p.key: p.value for p in onnx.load(str(models / "policy_int8.onnx")).metadata_props}
    assert meta["pdfs.ort_version"] == "1.32.0"
    assert meta["pdfs.ort_opt_level"] == "ORT_ENABLE_ALL"
    quant = json.loads(meta["pdfs.quantization"])
    assert quant["format"] == "QDQ" and quant["calibrate_method"] == "MinMax"


def test_untrained_placeholder_is_marked(models, manifest, headers):
    meta = {p.key: p.value for p in onnx.load(str(models / "policy.onnx")).metadata_props}
    untrained = json.loads(meta["pdfs.untrained"])
    assert manifest["untrained"] is untrained
    header = headers[0].read_text()
    assert re.search(rf"#define PDFS_POLICY_DEFAULT_UNTRAINED {1 if untrained else 0}\b", header)
    assert ("UNTRAINED POLICY" in header) is untrained
