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
    scale = onnx_export.parity_scale(ck, obs)
    assert (np.abs(got.astype(np.float64) - want) <= onnx_export.ONNX_VS_TORCH_ULPS * scale).all()
    assert np.abs(want).max() == 1.0  # the stress policy saturates: the final Clip is exercised


def test_the_parity_tolerance_follows_the_last_layers_terms(exported, parity_obs):
    """The torch/ONNX tolerance is relative to the last Gemm's term magnitudes: a checkpoint
    whose last layer is 8 times larger gets 8 times the tolerance (and still passes); a wrong
    graph constant is thousands of roundoff units off."""

    import torch

    ck, data = exported
    obs = parity_obs[0][:20_000]
    base = onnx_export.parity_scale(ck, obs)
    assert (base > 0).all() and base.max() < 1e-5

    class Scaled:                       # the same checkpoint, its last layer times 8
        def __getattr__(self, name):
            return getattr(ck, name)

        def actor(self):
            a = ck.actor()
            last = [m for m in a if isinstance(m, torch.nn.Linear)][-1]
            with torch.no_grad():
                last.weight.mul_(8.0)
                last.bias.mul_(8.0)
            return a

    big = Scaled()
    np.testing.assert_allclose(onnx_export.parity_scale(big, obs), 8 * base, rtol=1e-12)
    got = quantize.run(quantize.session(onnx_export.export_onnx(big)), obs).astype(np.float64)
    want = onnx_export.torch_actions(big, obs)
    inside = np.abs(want) < 1.0                  # where the final Clip does not hide the difference
    assert ((np.abs(got - want) / onnx_export.parity_scale(big, obs))[inside] <= onnx_export.ONNX_VS_TORCH_ULPS).all()
    # a wrong normalisation constant in the graph is far outside
    model = onnx.load_from_string(data)
    for init in model.graph.initializer:
        if init.dims == [12] and init.data_type == onnx.TensorProto.FLOAT:
            arr = onnx.numpy_helper.to_array(init).copy()
            arr[0] += 0.5
            init.CopyFrom(onnx.numpy_helper.from_array(arr, init.name))
            break
    bad = quantize.run(quantize.session(model.SerializeToString()), obs).astype(np.float64)
    ratio = np.abs(bad - onnx_export.torch_actions(ck, obs).astype(np.float64)) / base
    assert ratio.max() > 1000 * onnx_export.ONNX_VS_TORCH_ULPS


def test_export_is_deterministic(exported, stress_ckpt):
    _, data = exported
    assert onnx_export.export_onnx(load_checkpoint(stress_ckpt)) == data
