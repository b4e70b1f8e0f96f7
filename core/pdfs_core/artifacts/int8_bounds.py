"""The bound that keeps onnxruntime's int8 kernels exact on every CPU (docs/export.md,
"Exact on every CPU"), and the check the exporter applies to every model it writes.

Why a bound is needed. onnxruntime runs the quantized Gemms as `QGemm` through MLAS, whose
integer kernel depends on the CPU. Most accumulate int8 x int8 products straight into int32
and cannot overflow for our sizes: AVX-512 VNNI and AVX-VNNI (`VPDPBUSD`), AMX (`TDPBUSD`),
arm64 dot product (`SDOT`/`UDOT`) and i8mm (`SMMLA`). Two do not:

- x86-64 AVX2 and AVX-512BW without VNNI use `VPMADDUBSW`, which multiplies unsigned 8-bit
  activations (MLAS feeds it the activation codes as u8, 0..255) by signed 8-bit weights and
  adds *two adjacent products into a saturating int16* before widening to int32;
- arm64 without dot product (`QgemmS8S8KernelNeon`) does `SMULL` + `SMLAL`: two s8 x s8
  products summed in a (wrapping) int16, then `SADALP` into int32.

So a pair of products must fit in int16: |a1 w1 + a2 w2| <= 32767. With |a| <= 255 (the
widest activation representation either kernel uses) and every weight code |w| <= 64:

    |a1 w1 + a2 w2| <= 2 * 255 * 64 = 32640 <= 32767

whatever the pairing of K the kernel's packing chooses (AVX2 pairs k = 2j, 2j+1; we do not
rely on it). Full 8-bit symmetric weights (|w| <= 127) reach 2 * 255 * 127 = 64770 and do
saturate (shared/notes/int8-exactness.md: 13,917 of 20,000 inputs differed on an AVX2-only
EPYC). This is OpenVINO's documented 7-bit workaround and what onnxruntime's
`quantize_static(reduce_range=True)` produces for QInt8 weights: codes in [-64, 64].

The firmware and the NumPy reference accumulate in int32 and are exact for any int8 weight;
the bound is about onnxruntime on the host only, which is why it is an export check and not
a blob-format rule: a blob with 8-bit weights is still a valid blob.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdfs_core.errors import PdfsError

ACT_MAX = 255
"""the largest activation magnitude any MLAS int16-pair kernel multiplies (u8 codes)"""
INT16_MAX = 32767
WEIGHT_CODE_MAX = 64
"""|w| <= 64 for every weight code: 2 * ACT_MAX * WEIGHT_CODE_MAX = 32640 <= INT16_MAX"""

assert 2 * ACT_MAX * WEIGHT_CODE_MAX <= INT16_MAX < 2 * ACT_MAX * (WEIGHT_CODE_MAX + 1)


@dataclass(frozen=True)
class LayerBound:
    layer: int
    weight_code_max_abs: int
    over_bound: int
    """how many weight codes have |w| > WEIGHT_CODE_MAX"""
    pair_bound: int
    """2 * ACT_MAX * weight_code_max_abs: the largest int16 pair sum the layer can produce"""

    @property
    def ok(self) -> bool:
        return self.over_bound == 0


def layer_bounds(params) -> list[LayerBound]:
    """The bound per layer of a `PolicyParams` (the blob's numbers)."""
    out = []
    for index, layer in enumerate(params.layers):
        w = np.abs(np.asarray(layer.weight, dtype=np.int32))
        m = int(w.max()) if w.size else 0
        out.append(LayerBound(index, m, int((w > WEIGHT_CODE_MAX).sum()), 2 * ACT_MAX * m))
    return out


def check_ort_safe(params, what: str = "the quantized policy") -> list[LayerBound]:
    """Raises PdfsError if any weight code breaks the bound; returns the per-layer figures."""
    bounds = layer_bounds(params)
    bad = [b for b in bounds if not b.ok]
    if bad:
        worst = max(bad, key=lambda b: b.weight_code_max_abs)
        detail = ", ".join(f"layer {b.layer}: {b.over_bound} codes, max |w| {b.weight_code_max_abs}" for b in bad)
        raise PdfsError(
            f"{what} has int8 weight codes outside [-{WEIGHT_CODE_MAX}, {WEIGHT_CODE_MAX}] ({detail}): "
            f"a pair of products reaches {worst.pair_bound} > {INT16_MAX} and saturates in onnxruntime's "
            "int8 kernels on CPUs without VNNI (x86-64 AVX2 / AVX-512BW, arm64 without dot product)",
            hint="quantize the weights to 7 bits (quantize_static reduce_range=True, as pdfs export does); "
            "see docs/export.md 'Exact on every CPU'",
        )
    return bounds
