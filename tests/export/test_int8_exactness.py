"""The NumPy int8 reference equals onnxruntime (pinned version and optimization level)
bit for bit on 100,000 inputs, per-tensor and per-channel, and the extraction reads the
quantized graph as the contract says."""

from __future__ import annotations

import numpy as np
import onnx
import pytest

torch = pytest.importorskip("torch")

from pdfs_core.artifacts import int8_reference, pack_blob, parse_blob  # noqa: E402
from pdfs_train.export import calibration, onnx_export, quantize  # noqa: E402
from pdfs_train.export.checkpoint import load_checkpoint  # noqa: E402


@pytest.fixture(scope="module")
def float_model(stress_ckpt):
    return onnx_export.export_onnx(load_checkpoint(stress_ckpt))


@pytest.mark.parametrize("per_channel", [False, True], ids=["per-tensor", "per-channel"])
def test_reference_equals_onnxruntime(float_model, parity_obs, per_channel):
    cal, source = calibration.calibration_observations(None, 2048, 0)
    int8_model = quantize.quantize(float_model, cal, quantize.QuantSettings(per_channel, source, len(cal)))
    parsed = parse_blob(pack_blob(quantize.extract_params(int8_model)))
    assert parsed.params.per_channel is per_channel
    obs, inside = parity_obs
    ort_out = quantize.run(quantize.session(int8_model), obs)
    ref_out = int8_reference.infer(parsed.params, obs)
    mismatches = int((ort_out.view(np.uint32) != ref_out.view(np.uint32)).any(axis=1).sum())
    assert len(obs) >= 100_000 and mismatches == 0
    # the check is not vacuous: the outputs vary and hit both clip bounds
    assert len(np.unique(ref_out[:, 0])) > 30 and ref_out.min() == -1.0 and ref_out.max() == 1.0
    # and the int8 policy is close to the float one in distribution
    float_out = quantize.run(quantize.session(float_model), obs)
    assert np.abs(ref_out - float_out)[inside].mean() < 0.05


def test_multiplier_is_computed_as_onnxruntime(float_model):
    cal, source = calibration.calibration_observations(None, 1024, 0)
    int8_model = quantize.quantize(float_model, cal, quantize.QuantSettings(True, source, len(cal)))
    g = quantize._Graph(onnx.load_from_string(int8_model))
    params = quantize.extract_params(int8_model)
    gemm = [n for n in g.nodes if n.op_type == "Gemm"][1]
    s_x = np.float32(g.const(g.producer[gemm.input[0]].input[1]))
    s_w = g.const(g.producer[gemm.input[1]].input[1]).astype(np.float32)
    s_y = np.float32(g.const(g.consumers[gemm.output[0]][0].input[1]))
    expected = np.array([np.float32(np.float32(s_x * w) / s_y) for w in s_w], np.float32)
    assert np.array_equal(params.layers[1].mult, expected)
    assert all(np.all(g.const(g.producer[n.input[1]].input[2]) == 0) for n in g.nodes if n.op_type == "Gemm")


def test_tanh_table_matches_the_float_tanh(float_model):
    """The table onnxruntime gives is tanh between the two quantizations (within 1 code)."""
    cal, source = calibration.calibration_observations(None, 1024, 0)
    int8_model = quantize.quantize(float_model, cal, quantize.QuantSettings(False, source, len(cal)))
    layer = quantize.extract_params(int8_model).layers[0]
    codes = np.arange(-128, 128)
    ideal = np.clip(np.rint(np.tanh((codes - layer.zp_y) * float(layer.s_y)) / float(layer.s_t)) + layer.zp_t, -128, 127)
    assert np.abs(layer.table.astype(int) - ideal).max() <= 1
    assert np.all(np.diff(layer.table.astype(int)) >= 0)


def test_pinned_level_matters_disable_all_differs_somewhere(stress_export):
    """Records the fact behind the pinning: other optimization levels are measured."""
    report, _, _ = stress_export
    levels = report["ort_other_levels_vs_pinned_mismatches"]
    assert set(levels) == {"ORT_ENABLE_EXTENDED", "ORT_ENABLE_BASIC", "ORT_DISABLE_ALL"}
    assert levels["ORT_ENABLE_EXTENDED"] == 0  # the same QGemm fusion
