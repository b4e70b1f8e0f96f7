"""torch -> policy.onnx: onnx.checker, graph shape, metadata, and parity with the torch
policy on 100,000 inputs within the stated tolerance."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest

torch = pytest.importorskip("torch")

from pdfs_train.export import onnx_export, quantize  # noqa: E402
from pdfs_train.export.checkpoint import load_checkpoint  # noqa: E402


@pytest.fixture(scope="module")
def exported(stress_ckpt):
    ck = load_checkpoint(stress_ckpt)
    return ck, onnx_export.export_onnx(ck)


def test_checker_opset_and_graph(exported):
    _, data = exported
    model = onnx.load_from_string(data)
    onnx.checker.check_model(model, full_check=True)
    assert [o.version for o in model.opset_import if o.domain in ("", "ai.onnx")] == [17]
    assert [i.name for i in model.graph.input] == ["obs"] and [o.name for o in model.graph.output] == ["action"]
    dims = [d.dim_value or d.dim_param for d in model.graph.input[0].type.tensor_type.shape.dim]
    assert dims == ["N", 12]
    assert tuple(n.op_type for n in model.graph.node if n.op_type != "Constant") == onnx_export.GRAPH_OPS


def test_metadata(exported):
    ck, data = exported
    meta = {p.key: p.value for p in onnx.load_from_string(data).metadata_props}
    mean, inv_std = ck.normalisation()
    assert meta["pdfs.spec_id"] == "obs_v1" and meta["pdfs.act_spec"] == "act_v1"
    assert json.loads(meta["pdfs.dims"]) == [12, 64, 64, 3]
    assert np.array_equal(np.array(json.loads(meta["pdfs.obs_mean"]), np.float32), mean)
    assert np.array_equal(np.array(json.loads(meta["pdfs.obs_inv_std"]), np.float32), inv_std)
    assert json.loads(meta["pdfs.obs_clip"]) == 10.0
    action_map = json.loads(meta["pdfs.action_map"])
    assert [(f["name"], f["offset"], f["gain"]) for f in action_map["fields"]] == [
        ("freq", 3.0, 2.0), ("amp", 20.0, 10.0), ("steer", 0.0, 10.0)]
    assert json.loads(meta["pdfs.config"]) == ck.config
    assert meta["pdfs.checkpoint_sha256"] == ck.sha256
    assert meta["pdfs.exporter"].startswith("pdfs_train.export")


def test_normalisation_constants_in_graph(exported):
    ck, data = exported
    mean, inv_std = ck.normalisation()
    params = quantize._Graph(onnx.load_from_string(data))
    sub = next(n for n in params.nodes if n.op_type == "Sub")
    mul = next(n for n in params.nodes if n.op_type == "Mul")
    assert np.array_equal(params.const(sub.input[1]), mean)
    assert np.array_equal(params.const(mul.input[1]), inv_std)


def test_onnx_equals_torch(exported, parity_obs):
    ck, data = exported
    obs, _ = parity_obs
    got = quantize.run(quantize.session(data), obs)
    want = onnx_export.torch_actions(ck, obs)
    assert len(obs) == 100_000
    assert np.abs(got - want).max() <= onnx_export.ONNX_VS_TORCH_TOLERANCE
    assert np.abs(want).max() == 1.0  # the stress policy saturates: the final Clip is exercised


def test_export_is_deterministic(exported, stress_ckpt):
    _, data = exported
    assert onnx_export.export_onnx(load_checkpoint(stress_ckpt)) == data
