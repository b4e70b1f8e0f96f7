"""torch -> `policy.onnx` (docs/contracts.md section 6).

The exported module is the deployed policy: `clamp(actor(clamp((obs - mean) * inv_std,
-clip, clip)), -1, 1)`, float32, with mean/inv_std/clip as graph constants, so the ONNX file
alone maps raw obs_v1 features to the action. Exported with `torch.onnx.export` (the
TorchScript exporter, `dynamo=False`: the graph is Sub, Mul, Clip, Gemm, Tanh, Gemm, Tanh,
Gemm, Clip, which the quantizer and the firmware's arithmetic are written for), opset 17,
input `obs` [N, 12], output `action` [N, 3], checked with `onnx.checker` (full check) and
against the torch module on many inputs.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import onnx

from pdfs_core.errors import PdfsError
from pdfs_core.spec import act_v1
from pdfs_train.export import EXPORTER_NAME, EXPORTER_VERSION

OPSET = 17
OBS_CLIP = 10.0
INPUT_NAME = "obs"
OUTPUT_NAME = "action"
GRAPH_OPS = ("Sub", "Mul", "Clip", "Gemm", "Tanh", "Gemm", "Tanh", "Gemm", "Clip")
# torch vs onnxruntime on the float policy: both float32; they differ by the summation order
# of the Gemms and by the tanh implementations, and that difference grows with the size of the
# terms summed, i.e. with the weights. The tolerance is therefore relative: per action element,
# ONNX_VS_TORCH_ULPS units of float32 roundoff (2^-24) of the last Gemm's term magnitudes,
# sum_j |W3_ij h2_j| + |b3_i| (`parity_scale`). Measured (100,000 parity inputs, AMD EPYC):
# at most 2.08 of them on four checkpoints whose last-layer weights span 0.9-5.4 (absolute
# differences 1.4e-6-1.2e-5), at most 3.17 on six later ones (docs/export.md); a wrong export
# (a constant, a transposed Gemm) is off by 1e-2 or more, i.e. 1e4 of them.
ONNX_VS_TORCH_ULPS = 16.0
FLOAT32_ROUNDOFF = 2.0 ** -24

ACTION_MAP = {
    "spec": act_v1.SPEC_ID,
    "clip": [-1.0, 1.0],
    "fields": act_v1.fields(),
}


def check_training_normalisation(config: dict) -> None:
    """The deployed graph normalises with obs_rms and clips at OBS_CLIP (contracts.md 5); a
    policy trained otherwise would see other inputs on the board, so it is refused."""
    for section in ("ppo", "ppo_refine"):
        ppo = config.get(section)
        if not isinstance(ppo, dict):
            continue
        if ppo.get("norm_obs") is False:
            raise PdfsError(
                f"the checkpoint's config has {section}.norm_obs = false, but the deployed policy normalises its input",
                hint="train with observation normalisation (the obs_v1 deployment contract)",
            )
        clip = ppo.get("clip_obs")
        if clip is not None and float(clip) != OBS_CLIP:
            raise PdfsError(
                f"the checkpoint's config has {section}.clip_obs = {clip}, the deployed policy clips at {OBS_CLIP:g}",
                hint="train with clip_obs = 10 (contracts.md 5)",
            )


def deploy_module(ckpt):
    """The torch module that policy.onnx is exported from (float32, eval mode)."""
    import torch

    mean, inv_std = ckpt.normalisation()

    class DeployPolicy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.register_buffer("mean", torch.from_numpy(mean.copy()))
            self.register_buffer("inv_std", torch.from_numpy(inv_std.copy()))
            self.actor = ckpt.actor()

        def forward(self, obs):
            z = torch.clamp((obs - self.mean) * self.inv_std, -OBS_CLIP, OBS_CLIP)
            return torch.clamp(self.actor(z), -1.0, 1.0)

    return DeployPolicy().eval()


def _json_floats(values) -> str:
    return json.dumps([float(v) for v in np.asarray(values, dtype=np.float32)])


def metadata(ckpt) -> dict[str, str]:
    mean, inv_std = ckpt.normalisation()
    return {
        "pdfs.spec_id": ckpt.spec_id,
        "pdfs.act_spec": act_v1.SPEC_ID,
        "pdfs.dims": json.dumps([12, 64, 64, 3]),
        "pdfs.obs_mean": _json_floats(mean),
        "pdfs.obs_inv_std": _json_floats(inv_std),
        "pdfs.obs_clip": json.dumps(OBS_CLIP),
        "pdfs.action_map": json.dumps(ACTION_MAP, sort_keys=True),
        "pdfs.config": json.dumps(ckpt.config, sort_keys=True),
        "pdfs.checkpoint_sha256": ckpt.sha256 or "",
        "pdfs.checkpoint_stage": ckpt.stage,
        "pdfs.checkpoint_seed": str(ckpt.seed),
        "pdfs.checkpoint_git_rev": ckpt.git_rev,
        "pdfs.untrained": json.dumps(ckpt.untrained),
        "pdfs.exporter": f"{EXPORTER_NAME} {EXPORTER_VERSION}",
    }


def set_metadata(model: onnx.ModelProto, props: dict[str, str]) -> None:
    """Replaces the model's metadata_props with props (sorted by key, for stable bytes)."""
    del model.metadata_props[:]
    for key in sorted(props):
        entry = model.metadata_props.add()
        entry.key, entry.value = key, props[key]


def read_metadata(model: onnx.ModelProto) -> dict[str, str]:
    return {p.key: p.value for p in model.metadata_props}


def _inline_identity_initializers(model: onnx.ModelProto) -> None:
    """The TorchScript exporter shares equal parameters (e.g. two all-zero biases of an
    untrained net) as one initializer plus `Identity` nodes; give each its own copy again
    so every Gemm reads its own constants (what the quantizer and the extraction expect)."""
    inits = {t.name: t for t in model.graph.initializer}
    keep = []
    for node in model.graph.node:
        if node.op_type == "Identity" and node.input[0] in inits:
            copy = onnx.TensorProto()
            copy.CopyFrom(inits[node.input[0]])
            copy.name = node.output[0]
            model.graph.initializer.append(copy)
        else:
            keep.append(node)
    del model.graph.node[:]
    model.graph.node.extend(keep)


def export_onnx(ckpt) -> bytes:
    """policy.onnx bytes for a loaded checkpoint (validated: checker, graph shape)."""
    import io

    import torch

    check_training_normalisation(ckpt.config)
    module = deploy_module(ckpt)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # the TorchScript exporter announces its deprecation; it is the one that keeps the
        # plain Gemm graph and it is what this pinned torch provides without onnxscript
        warnings.simplefilter("ignore", category=DeprecationWarning)
        warnings.simplefilter("ignore", category=FutureWarning)
        warnings.filterwarnings("ignore", message=".*legacy TorchScript-based ONNX export.*")
        torch.onnx.export(
            module,
            (torch.zeros(1, 12, dtype=torch.float32),),
            buffer,
            dynamo=False,
            opset_version=OPSET,
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "N"}, OUTPUT_NAME: {0: "N"}},
            do_constant_folding=True,
        )
    model = onnx.load_from_string(buffer.getvalue())
    _inline_identity_initializers(model)
    ops = tuple(n.op_type for n in model.graph.node if n.op_type != "Constant")
    if ops != GRAPH_OPS:
        raise PdfsError(
            f"torch.onnx.export produced the ops {list(ops)}, expected {list(GRAPH_OPS)}",
            hint="this exporter is pinned to torch 2.13's TorchScript ONNX exporter; install the pinned torch",
        )
    model.doc_string = "PD-FS policy (obs_v1 -> act_v1), float32; see docs/contracts.md section 6"
    model.graph.name = "pdfs_policy"
    set_metadata(model, metadata(ckpt))
    onnx.checker.check_model(model, full_check=True)
    return model.SerializeToString()


def torch_actions(ckpt, obs: np.ndarray) -> np.ndarray:
    """The deployed torch policy on raw observations (float32), in chunks."""
    import torch

    module = deploy_module(ckpt)
    out = []
    with torch.no_grad():
        for start in range(0, len(obs), 8192):
            out.append(module(torch.from_numpy(np.ascontiguousarray(obs[start : start + 8192]))).numpy())
    return np.concatenate(out).astype(np.float32)


def parity_scale(ckpt, obs: np.ndarray) -> np.ndarray:
    """(N, 3) the float32 roundoff unit of each action element of the deployed policy on raw
    observations: 2^-24 * (sum_j |W3_ij h2_j| + |b3_i|), h2 the last hidden layer, computed in
    float64 from the checkpoint (the same on every CPU to float64 rounding). The torch/ONNX
    difference is compared against ONNX_VS_TORCH_ULPS of it."""
    import torch

    mean, inv_std = ckpt.normalisation()
    lins = [m for m in ckpt.actor() if isinstance(m, torch.nn.Linear)]
    W = [m.weight.detach().double().numpy() for m in lins]
    b = [m.bias.detach().double().numpy() for m in lins]
    h = np.clip((np.asarray(obs, np.float64) - mean.astype(np.float64)) * inv_std.astype(np.float64),
                -OBS_CLIP, OBS_CLIP)
    for k in range(len(W) - 1):
        h = np.tanh(h @ W[k].T + b[k])
    return FLOAT32_ROUNDOFF * (np.abs(h) @ np.abs(W[-1]).T + np.abs(b[-1]))
