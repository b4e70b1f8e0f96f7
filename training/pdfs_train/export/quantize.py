"""policy.onnx -> policy_int8.onnx with onnxruntime's own tooling, and the blob parameters.

`quantize_static`: QDQ format, int8 activations (asymmetric, MinMax calibration) and int8
weights (symmetric, zero point 0, 7-bit range [-64, 64]: `reduce_range=True`), per-tensor or
per-channel (axis 0 of the [out, in] weights), only the three Gemms quantized (`op_types_to_quantize=["Gemm"]`): the
normalisation (Sub, Mul, Clip) and the final Clip stay float32 as contracts.md 6 says.

Exactness is only defined with the onnxruntime version and the session optimization level
pinned (shared/notes/int8-exactness.md): at ORT_ENABLE_ALL onnxruntime fuses
DQ -> Gemm -> Q into com.microsoft QGemm (int32 accumulate, float32 multiplier
`(s_x * s_w) / s_y`, round half to even), which is the arithmetic the blob encodes.
Every session here is made by `session()` with `ORT_OPT_LEVEL` and one thread.

The 7-bit weights are what makes the answer the same on every CPU: without VNNI, MLAS adds
two u8 x s8 products in a saturating int16, and 8-bit weights overflow it
(`pdfs_core.artifacts.int8_bounds` has the derivation; the exporter checks the bound on every
model it writes).

`extract_params` reads the quantized graph back into `PolicyParams` (the blob's numbers):
scales, zero points, int8 weights, int32 biases, M = float32(float32(s_x * s_w[o]) / s_y),
and each tanh as a 256-entry table made by running onnxruntime itself on all 256 codes
through the same DequantizeLinear -> Tanh -> QuantizeLinear nodes.
"""

from __future__ import annotations

import json
import logging
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

from pdfs_core.artifacts import ort_check
from pdfs_core.artifacts.ort_check import run, session  # noqa: F401 (the exporter's sessions: ORT_ENABLE_ALL, one thread)
from pdfs_core.artifacts.blob import LayerParams, PolicyParams
from pdfs_core.errors import PdfsError
from pdfs_core.spec import act_v1
from pdfs_train.export.onnx_export import INPUT_NAME, OPSET, read_metadata, set_metadata

ORT_VERSION = ort.__version__
ORT_OPT_LEVEL_NAME = ort_check.ORT_OPT_LEVEL_NAME
ORT_OPT_LEVEL = getattr(ort.GraphOptimizationLevel, ORT_OPT_LEVEL_NAME)
PINNED_ORT_VERSION = "1.32.0"
CALIBRATE_METHOD = "MinMax"
CALIBRATION_BATCH = 256
REDUCE_RANGE = True
"""weights in [-64, 64] so that no onnxruntime int8 kernel saturates (int8_bounds)"""


def check_ort_version() -> None:
    if ORT_VERSION != PINNED_ORT_VERSION:
        raise PdfsError(
            f"onnxruntime {ORT_VERSION} is installed; the int8 exactness is established for {PINNED_ORT_VERSION}",
            hint=f"pip install onnxruntime=={PINNED_ORT_VERSION} (the version pyproject.toml pins)",
        )


class _Reader:
    def __init__(self, obs: np.ndarray):
        self.batches = [obs[i : i + CALIBRATION_BATCH] for i in range(0, len(obs), CALIBRATION_BATCH)]

    def get_next(self):
        return {INPUT_NAME: self.batches.pop(0)} if self.batches else None


@dataclass
class QuantSettings:
    per_channel: bool
    calibration_source: str
    calibration_count: int

    def as_dict(self) -> dict:
        return {
            "format": "QDQ",
            "activation_type": "QInt8 (asymmetric)",
            "weight_type": "QInt8 (symmetric, zero point 0, 7-bit codes [-64, 64]: reduce_range)",
            "reduce_range": REDUCE_RANGE,
            "per_channel": self.per_channel,
            "calibrate_method": CALIBRATE_METHOD,
            "op_types_to_quantize": ["Gemm"],
            "calibration": self.calibration_source,
            "calibration_count": self.calibration_count,
            "onnxruntime": ORT_VERSION,
            "session_optimization_level": ORT_OPT_LEVEL_NAME,
        }


def quantize(float_onnx: bytes, calibration: np.ndarray, settings: QuantSettings) -> bytes:
    """policy_int8.onnx bytes: quantize_static, then the float model's metadata plus the
    quantization settings (pdfs.quantization, pdfs.ort_version, pdfs.ort_opt_level)."""
    from onnxruntime.quantization import CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType, quantize_static

    class Reader(_Reader, CalibrationDataReader):
        pass

    calibration = np.ascontiguousarray(calibration, dtype=np.float32)
    extra = {"ActivationSymmetric": False, "WeightSymmetric": True}
    with tempfile.TemporaryDirectory(prefix="pdfs-quant-") as tmp:
        src, dst = Path(tmp) / "policy.onnx", Path(tmp) / "policy_int8.onnx"
        src.write_bytes(float_onnx)
        root = logging.getLogger()
        level = root.level
        root.setLevel(logging.ERROR)  # quantize_static logs advice ("consider pre-processing") on the root logger
        try:
            quantize_static(
                str(src),
                str(dst),
                Reader(calibration),
                quant_format=QuantFormat.QDQ,
                op_types_to_quantize=["Gemm"],
                per_channel=settings.per_channel,
                activation_type=QuantType.QInt8,
                weight_type=QuantType.QInt8,
                calibrate_method=CalibrationMethod.MinMax,
                reduce_range=REDUCE_RANGE,
                extra_options=extra,
            )
        finally:
            root.setLevel(level)
        model = onnx.load(str(dst))
    props = read_metadata(onnx.load_from_string(float_onnx))
    props["pdfs.quantization"] = json.dumps(settings.as_dict(), sort_keys=True)
    props["pdfs.ort_version"] = ORT_VERSION
    props["pdfs.ort_opt_level"] = ORT_OPT_LEVEL_NAME
    set_metadata(model, props)
    model.doc_string = "PD-FS policy, int8 QDQ (onnxruntime quantize_static); see docs/contracts.md section 6"
    onnx.checker.check_model(model, full_check=True)
    return model.SerializeToString()


# ---- reading the quantized graph back ---------------------------------------------------------


class _Graph:
    def __init__(self, model: onnx.ModelProto):
        self.init = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
        for node in model.graph.node:
            if node.op_type == "Constant":
                self.init[node.output[0]] = numpy_helper.to_array(node.attribute[0].t)
        self.producer = {o: n for n in model.graph.node for o in n.output}
        self.consumers: dict[str, list] = {}
        for node in model.graph.node:
            for name in node.input:
                self.consumers.setdefault(name, []).append(node)
        self.nodes = list(model.graph.node)

    def const(self, name: str) -> np.ndarray:
        if name not in self.init:
            raise PdfsError(f"quantized graph: {name} is not a constant", hint="unexpected quantize_static output")
        return self.init[name]

    def only_consumer(self, tensor: str, op_type: str):
        nodes = self.consumers.get(tensor, [])
        if len(nodes) != 1 or nodes[0].op_type != op_type:
            got = [n.op_type for n in nodes]
            raise PdfsError(f"quantized graph: {tensor} feeds {got}, expected one {op_type}", hint="unexpected quantize_static output")
        return nodes[0]

    def producer_of(self, tensor: str, op_type: str):
        node = self.producer.get(tensor)
        if node is None or node.op_type != op_type:
            got = node.op_type if node is not None else "a graph input/initializer"
            raise PdfsError(f"quantized graph: {tensor} comes from {got}, expected {op_type}", hint="unexpected quantize_static output")
        return node

    def qparams(self, node) -> tuple[np.float32, int]:
        scale = self.const(node.input[1])
        zp = self.const(node.input[2])
        if scale.size != 1 or zp.size != 1 or zp.dtype != np.int8:
            raise PdfsError(f"quantized graph: {node.name} has non-scalar or non-int8 activation quantization")
        return np.float32(scale.reshape(())), int(zp.reshape(()))


def tanh_table(s_y: np.float32, zp_y: int, s_t: np.float32, zp_t: int) -> np.ndarray:
    """int8 [256]: onnxruntime's DequantizeLinear(s_y, zp_y) -> Tanh -> QuantizeLinear(s_t,
    zp_t) on every code -128..127, at the pinned optimization level."""
    nodes = [
        helper.make_node("DequantizeLinear", ["code", "s_y", "zp_y"], ["y"]),
        helper.make_node("Tanh", ["y"], ["t"]),
        helper.make_node("QuantizeLinear", ["t", "s_t", "zp_t"], ["out"]),
    ]
    inits = [
        numpy_helper.from_array(np.array(s_y, np.float32), "s_y"),
        numpy_helper.from_array(np.array(zp_y, np.int8), "zp_y"),
        numpy_helper.from_array(np.array(s_t, np.float32), "s_t"),
        numpy_helper.from_array(np.array(zp_t, np.int8), "zp_t"),
    ]
    graph = helper.make_graph(
        nodes,
        "pdfs_tanh_table",
        [helper.make_tensor_value_info("code", TensorProto.INT8, [256])],
        [helper.make_tensor_value_info("out", TensorProto.INT8, [256])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    codes = np.arange(-128, 128, dtype=np.int8)
    return session(model.SerializeToString()).run(None, {"code": codes})[0].astype(np.int8)


def extract_params(int8_onnx: bytes) -> PolicyParams:
    """The blob parameters of a quantized policy (see the module docstring)."""
    g = _Graph(onnx.load_from_string(int8_onnx))
    sub = next((n for n in g.nodes if n.op_type == "Sub"), None)
    mul = next((n for n in g.nodes if n.op_type == "Mul"), None)
    if sub is None or mul is None or sub.input[0] != INPUT_NAME:
        raise PdfsError("quantized graph: the normalisation Sub/Mul on the input is missing")
    mean = g.const(sub.input[1]).astype(np.float32)
    inv_std = g.const(mul.input[1]).astype(np.float32)
    clip_node = g.only_consumer(mul.output[0], "Clip")
    lo, hi = g.const(clip_node.input[1]), g.const(clip_node.input[2])
    if float(lo) != -float(hi):
        raise PdfsError(f"quantized graph: normalisation clip [{float(lo)}, {float(hi)}] is not symmetric")
    clip = np.float32(hi)

    q_in = g.only_consumer(clip_node.output[0], "QuantizeLinear")
    s_in, zp_in = g.qparams(q_in)
    gemms = [n for n in g.nodes if n.op_type == "Gemm"]
    layers: list[LayerParams] = []
    per_channel = False
    for index, gemm in enumerate(gemms):
        attrs = {a.name: helper.get_attribute_value(a) for a in gemm.attribute}
        if attrs.get("transB", 0) != 1 or attrs.get("transA", 0) != 0 or attrs.get("alpha", 1.0) != 1.0 or attrs.get("beta", 1.0) != 1.0:
            raise PdfsError(f"quantized graph: Gemm {gemm.name} has attributes {attrs}, expected transB=1 only")
        dq_x = g.producer_of(gemm.input[0], "DequantizeLinear")
        dq_w = g.producer_of(gemm.input[1], "DequantizeLinear")
        dq_b = g.producer_of(gemm.input[2], "DequantizeLinear")
        s_x, zp_x = g.qparams(dq_x)
        w_q = g.const(dq_w.input[0])
        s_w = g.const(dq_w.input[1]).astype(np.float32)
        zp_w = g.const(dq_w.input[2])
        b_q = g.const(dq_b.input[0])
        if w_q.dtype != np.int8 or np.any(zp_w != 0):
            raise PdfsError(f"quantized graph: layer {index} weights are not symmetric int8 (zero point {zp_w})")
        if b_q.dtype != np.int32:
            raise PdfsError(f"quantized graph: layer {index} bias is {b_q.dtype}, expected int32")
        n_out = w_q.shape[0]
        if s_w.size == n_out and n_out > 1:
            per_channel = True
        s_w = np.broadcast_to(s_w.reshape(-1), (n_out,)).astype(np.float32)
        q_y = g.only_consumer(gemm.output[0], "QuantizeLinear")
        s_y, zp_y = g.qparams(q_y)
        # onnxruntime QGemm: output scale = a_scale * b_scale[o] / y_scale, in float32
        mult = ((np.float32(s_x) * s_w).astype(np.float32) / np.float32(s_y)).astype(np.float32)
        if index == 0:
            if (s_x, zp_x) != (s_in, zp_in) or dq_x.input[0] != q_in.output[0]:
                raise PdfsError("quantized graph: the first Gemm's input is not the quantized normalisation output")
        else:
            prev = layers[-1]
            if (s_x, zp_x) != (prev.s_t, prev.zp_t):
                raise PdfsError(f"quantized graph: layer {index} input quantization differs from the tanh output's")
        layer = LayerParams(s_y=s_y, zp_y=zp_y, mult=mult, bias=b_q.astype(np.int32), weight=w_q.astype(np.int8))
        dq_y = g.only_consumer(q_y.output[0], "DequantizeLinear")
        if index < len(gemms) - 1:
            tanh = g.only_consumer(dq_y.output[0], "Tanh")
            q_t = g.only_consumer(tanh.output[0], "QuantizeLinear")
            layer.s_t, layer.zp_t = g.qparams(q_t)
            layer.table = tanh_table(s_y, zp_y, layer.s_t, layer.zp_t)
        else:
            final = g.only_consumer(dq_y.output[0], "Clip")
            if (float(g.const(final.input[1])), float(g.const(final.input[2]))) != (-1.0, 1.0):
                raise PdfsError("quantized graph: the final Clip is not [-1, 1]")
        layers.append(layer)
    dims = (int(mean.shape[0]),) + tuple(layer.out_dim for layer in layers)
    return PolicyParams(
        dims=dims,
        mean=mean,
        inv_std=inv_std,
        clip=clip,
        s_in=s_in,
        zp_in=zp_in,
        layers=layers,
        act_offset=np.array(act_v1.OFFSET, np.float32),
        act_gain=np.array(act_v1.GAIN, np.float32),
        per_channel=per_channel,
    )
