"""NumPy int8 reference of the quantized policy (docs/contracts.md section 6, "the integer
arithmetic every implementation follows"), run on the parameters a blob holds.

It equals onnxruntime's output for `policy_int8.onnx` bit for bit at the pinned version and
optimization level (checked by `pdfs export` and tests/export on >= 1e5 inputs), and the C
kernel (`firmware/src/core/policy.c`) equals it on the test vectors. Every step is float32 or
int32 exactly as written in the contract:

1. `z = clamp((x - mean) * inv_std, -clip, clip)`; `zq = sat8(rhe(z / s_in) + zp_in)`,
   clamping in float before rounding (as onnxruntime's MLAS does; a NaN feature quantizes
   to the lowest code, -128).
2. per layer: `acc = b_q + sum_i (xq_i - zp_x) w_q[o][i]` in int32 (wrapping, as MLAS),
   `y = sat8(rhe(float32(acc) * M[o]) + zp_y)`.
3. hidden layers: `xq = table[y + 128]`.
4. `a = clamp(float32(y - zp_y) * s_y, -1, 1)`.

`rhe` is round half to even (np.rint; C nearbyintf / ARM vcvtr in the default mode).
No torch: the host can run it.
"""

from __future__ import annotations

import numpy as np

from pdfs_core.artifacts.blob import PolicyParams


def requantize(values: np.ndarray, zero_point: int) -> np.ndarray:
    """sat8(rhe(values) + zero_point) for float32 values, clamping in float first (NaN
    goes to the lowest code). Returns int32."""
    lo = np.float32(-128 - zero_point)
    hi = np.float32(127 - zero_point)
    clamped = np.where(values >= lo, values, lo)  # NaN >= lo is False
    clamped = np.minimum(clamped, hi)
    return np.rint(clamped).astype(np.int32) + np.int32(zero_point)


def quantize_input(params: PolicyParams, obs: np.ndarray) -> np.ndarray:
    """Raw features [N, dims0] -> input codes zq [N, dims0] (int32)."""
    x = np.asarray(obs, dtype=np.float32)
    z = (x - params.mean) * params.inv_std
    clip = np.float32(params.clip)
    z = np.minimum(np.maximum(z, -clip), clip)  # NaN stays NaN (then the lowest code)
    return requantize(z / np.float32(params.s_in), params.zp_in)


def infer(params: PolicyParams, obs: np.ndarray, return_codes: bool = False):
    """Actions [N, dims_L] (float32, in [-1, 1]) for raw observations [N, dims0].

    With return_codes, also returns (zq, codes): zq the input codes [N, dims0] and codes a
    list with, per layer, the requantized Linear outputs y [N, out] (int8 values as int32),
    which is what `pdfs_policy_infer` writes to codes_out.
    """
    obs = np.asarray(obs, dtype=np.float32)
    if obs.ndim != 2 or obs.shape[1] != params.dims[0]:
        raise ValueError(f"observations must be [N, {params.dims[0]}], got {list(obs.shape)}")
    zq = quantize_input(params, obs)
    xq, zp_x = zq, params.zp_in
    codes = []
    n_layers = len(params.layers)
    y = None
    for index, layer in enumerate(params.layers):
        acc = (xq.astype(np.int64) - zp_x) @ layer.weight.astype(np.int64).T + layer.bias.astype(np.int64)
        acc = acc.astype(np.int32)  # int32 wrap, as the int32 accumulators of MLAS and the C kernel
        y = requantize(acc.astype(np.float32) * layer.mult, layer.zp_y)
        codes.append(y)
        if index < n_layers - 1:
            xq = layer.table.astype(np.int32)[y + 128]
            zp_x = layer.zp_t
    last = params.layers[-1]
    action = (y - np.int32(last.zp_y)).astype(np.float32) * np.float32(last.s_y)
    action = np.minimum(np.maximum(action, np.float32(-1.0)), np.float32(1.0)).astype(np.float32)
    if return_codes:
        return action, zq, codes
    return action


def to_gait(params: PolicyParams, action: np.ndarray) -> np.ndarray:
    """Physical gait (act_v1: Hz, deg, deg) = act_offset + act_gain * a, in float32."""
    return (params.act_offset + params.act_gain * np.asarray(action, np.float32)).astype(np.float32)
