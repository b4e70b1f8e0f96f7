"""Test vectors: raw observations, the int8 codes at each layer and the actions of the
Python int8 reference (docs/contracts.md section 6, "Test vectors").

`models/vectors.json` and `firmware/test/vectors/policy_vectors.h` hold the same vectors;
the header also embeds the blob they were made from, so the C unit test checks the kernel
on exactly that policy, and separately that the compiled-in policy is the same one.
Floats are written exactly (JSON: the shortest decimal that reads back to the same float32;
C: hexadecimal float literals).
"""

from __future__ import annotations

import json

import numpy as np

from pdfs_core.artifacts import int8_reference
from pdfs_core.artifacts.blob import ParsedBlob
from pdfs_train.export.calibration import parity_observations

FORMAT = "pdfs-policy-vectors-1"


TIE_ROWS = 8


def _tie_feature(mean: np.float32, inv_std: np.float32, s_in: np.float32, k: int) -> np.float32 | None:
    """A raw feature x for which the input quantizer sees exactly k + 0.5 (a rounding tie:
    round half to even and round half away from zero differ when k is even), or None."""
    q = np.float32(k + 0.5)
    z = np.float32(q * s_in)
    if np.float32(z / s_in) != q:
        return None
    x = np.float32(float(mean) + float(z) / float(inv_std))
    down = up = x
    for _ in range(64):  # search a few ulps around the real-number solution
        for c in (down, up):
            if np.float32((c - mean) * inv_std) == z:
                return np.float32(c)
        down = np.nextafter(down, np.float32(-np.inf))
        up = np.nextafter(up, np.float32(np.inf))
    return None


def tie_inputs(parsed: ParsedBlob, n_rows: int, rng: np.random.Generator) -> np.ndarray:
    """Rows whose features hit exact rounding ties of the input quantization (so the test
    vectors pin down round-half-even, which random inputs almost never exercise)."""
    p = parsed.params
    clip_codes = int(np.floor(float(p.clip) / float(p.s_in))) - 1
    lo_k, hi_k = max(-128 - p.zp_in, -clip_codes), min(126 - p.zp_in, clip_codes)
    rows = []
    for _ in range(n_rows):
        row = np.empty(p.dims[0], np.float32)
        for i in range(p.dims[0]):
            value = None
            for _attempt in range(20):
                k = int(rng.integers(lo_k, hi_k + 1))
                value = _tie_feature(p.mean[i], p.inv_std[i], p.s_in, k)
                if value is not None:
                    break
            row[i] = value if value is not None else p.mean[i]
        rows.append(row)
    return np.array(rows, dtype=np.float32).reshape(n_rows, p.dims[0])


def vector_inputs(parsed: ParsedBlob, n: int, rng: np.random.Generator, pool: np.ndarray | None = None) -> np.ndarray:
    """n observations: fixed corner cases, rows of exact input-rounding ties, a quarter
    picked from pool (the calibration observations: policy rollouts), the rest draws of the
    parity distribution (in-distribution and wide rows)."""
    p = parsed.params
    mean = p.mean.astype(np.float64)
    far = 50.0 * float(p.clip) / p.inv_std.astype(np.float64)
    special = [
        np.zeros(p.dims[0]),  # everything 0
        mean,  # z = 0 exactly
        mean + far,  # every feature clipped at +clip
        mean - far,  # ... at -clip
        np.full(p.dims[0], 1.0e30),  # huge finite values
        np.full(p.dims[0], -1.0e30),
        np.array([1.0, 0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]),  # a trial start, 1 m ahead
    ]
    rows = np.array(special, dtype=np.float32)
    rows = np.concatenate([rows, tie_inputs(parsed, TIE_ROWS, rng)])[:n]
    if pool is not None and len(pool) and n > len(rows):
        take = min(len(pool), (n - len(rows)) // 4)
        rows = np.concatenate([rows, np.asarray(pool, np.float32)[np.sort(rng.choice(len(pool), take, replace=False))]])
    rest = n - len(rows)
    if rest > 0:
        drawn, _ = parity_observations(rest, rng)
        rows = np.concatenate([rows, drawn])
    return rows.astype(np.float32)


def make_vectors(parsed: ParsedBlob, obs: np.ndarray) -> dict:
    action, zq, codes = int8_reference.infer(parsed.params, obs, return_codes=True)
    p = parsed.params
    items = []
    for i in range(len(obs)):
        items.append(
            {
                "obs": [float(v) for v in obs[i]],
                "zq": [int(v) for v in zq[i]],
                "codes": [[int(v) for v in layer[i]] for layer in codes],
                "action": [float(v) for v in action[i]],
            }
        )
    return {
        "format": FORMAT,
        "spec_id": p.spec_id,
        "dims": list(p.dims),
        "policy_hash": parsed.policy_hash.hex(),
        "policy_crc32": f"0x{parsed.crc32:08X}",
        "blob_size": parsed.size,
        "codes_layout": "per layer l, the requantized Linear outputs y (before the tanh table), as pdfs_policy_infer's codes_out",
        "count": len(items),
        "vectors": items,
    }


def vectors_json(doc: dict) -> str:
    """Stable text: the header fields, then one vector per line."""
    head = {k: v for k, v in doc.items() if k != "vectors"}
    lines = [json.dumps(v, separators=(",", ":")) for v in doc["vectors"]]
    text = json.dumps(head, indent=1)[:-2]  # drop the closing "\n}"
    return text + ',\n "vectors": [\n  ' + ",\n  ".join(lines) + "\n ]\n}\n"


def c_float(value: float) -> str:
    """An exact C float literal (hexadecimal) for a float32 value."""
    v = float(np.float32(value))
    if not np.isfinite(v):
        raise ValueError(f"cannot write {v} as a C float literal")
    text = v.hex()  # e.g. '-0x1.8000000000000p+1'
    mantissa, exponent = text.split("p")
    if "." in mantissa:
        mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}p{exponent}f"


def c_bytes(data: bytes, indent: str = "    ", per_line: int = 12) -> str:
    rows = []
    for i in range(0, len(data), per_line):
        rows.append(indent + ", ".join(f"0x{b:02X}" for b in data[i : i + per_line]) + ",")
    return "\n".join(rows)


def vectors_c_header(doc: dict, blob: bytes, provenance_lines: list[str]) -> str:
    n = doc["count"]
    dims = doc["dims"]
    n_codes = sum(dims[1:])
    hash_bytes = bytes.fromhex(doc["policy_hash"])
    out = [
        "/*",
        " * GENERATED by `pdfs export` (pdfs_train.export.vectors) -- do not edit; re-run the export.",
        " * Test vectors of the int8 policy: raw obs_v1 features, the expected int8 codes of every",
        " * layer (the requantized Linear outputs, as pdfs_policy_infer's codes_out) and the expected",
        " * actions, all from the Python int8 reference (core/pdfs_core/artifacts/int8_reference.py).",
        " * The C kernel must reproduce them with 0 mismatches (firmware/test/test_policy).",
    ]
    out += [" * " + line.replace("*/", "* /") for line in provenance_lines]
    out += [
        " */",
        "#ifndef PDFS_TEST_POLICY_VECTORS_H",
        "#define PDFS_TEST_POLICY_VECTORS_H",
        "",
        "#include <stdint.h>",
        "",
        f"#define PDFS_VECTORS_COUNT {n}u",
        f"#define PDFS_VECTORS_OBS_DIM {dims[0]}u",
        f"#define PDFS_VECTORS_ACT_DIM {dims[-1]}u",
        f"#define PDFS_VECTORS_N_CODES {n_codes}u",
        f"#define PDFS_VECTORS_POLICY_CRC32 {doc['policy_crc32']}u",
        f"#define PDFS_VECTORS_BLOB_SIZE {len(blob)}u",
        "",
        "static const uint8_t pdfs_vectors_policy_hash[8] = {" + ", ".join(f"0x{b:02X}" for b in hash_bytes) + "};",
        "",
        "/* the blob the vectors were made from (models/policy.bin) */",
        f"static const uint8_t pdfs_vectors_blob[{len(blob)}] __attribute__((aligned(4))) = {{",
        c_bytes(blob),
        "};",
        "",
        f"static const float pdfs_vectors_obs[{n}][{dims[0]}] = {{",
    ]
    for v in doc["vectors"]:
        out.append("    {" + ", ".join(c_float(x) for x in v["obs"]) + "},")
    out += ["};", "", f"static const int8_t pdfs_vectors_codes[{n}][{n_codes}] = {{"]
    for v in doc["vectors"]:
        flat = [c for layer in v["codes"] for c in layer]
        out.append("    {" + ", ".join(str(c) for c in flat) + "},")
    out += ["};", "", f"static const float pdfs_vectors_action[{n}][{dims[-1]}] = {{"]
    for v in doc["vectors"]:
        out.append("    {" + ", ".join(c_float(x) for x in v["action"]) + "},")
    out += ["};", "", "#endif /* PDFS_TEST_POLICY_VECTORS_H */", ""]
    return "\n".join(out)
