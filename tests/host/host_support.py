"""Builders shared by the host tests (imported by name: a module called `conftest` is
ambiguous when several test folders have one)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def make_blob(seed: int = 0, dims=(12, 64, 64, 3)) -> bytes:
    """A valid pdfs-policy v1 blob with deterministic pseudo-random parameters."""
    from pdfs_core.artifacts.blob import LayerParams, PolicyParams, pack_blob

    rng = np.random.default_rng(seed)
    layers = []
    for i in range(len(dims) - 1):
        n_in, n_out = dims[i], dims[i + 1]
        layer = LayerParams(
            s_y=np.float32(0.05), zp_y=0, mult=np.full(n_out, 0.01, np.float32),
            bias=rng.integers(-1000, 1000, n_out).astype(np.int32),
            weight=rng.integers(-127, 128, (n_out, n_in)).astype(np.int8))
        if i < len(dims) - 2:
            layer.s_t, layer.zp_t = np.float32(1 / 127), 0
            layer.table = np.clip(np.round(np.tanh((np.arange(256) - 128) * 0.05) * 127), -127, 127).astype(np.int8)
        layers.append(layer)
    params = PolicyParams(dims=tuple(dims), mean=rng.normal(size=dims[0]).astype(np.float32),
                          inv_std=np.full(dims[0], 1.5, np.float32), clip=np.float32(10), s_in=np.float32(0.08),
                          zp_in=0, layers=layers)
    return pack_blob(params, expected_dims=dims)


def make_host_policy_onnx(path: Path, spec_id: str = "obs_v1") -> Path:
    """A float policy.onnx with the contract's interface (obs[N,12] -> Sub, Mul, Clip ->
    MLP -> Clip(-1,1) -> action[N,3]) and pdfs metadata."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(3)
    mean = np.zeros(12, np.float32)
    inv_std = np.ones(12, np.float32)
    w = [rng.normal(scale=0.3, size=s).astype(np.float32) for s in ((12, 16), (16, 3))]
    inits = [numpy_helper.from_array(mean, "mean"), numpy_helper.from_array(inv_std, "inv_std"),
             numpy_helper.from_array(np.array(-10, np.float32), "lo"), numpy_helper.from_array(np.array(10, np.float32), "hi"),
             numpy_helper.from_array(np.array(-1, np.float32), "m1"), numpy_helper.from_array(np.array(1, np.float32), "p1"),
             numpy_helper.from_array(w[0], "w0"), numpy_helper.from_array(w[1], "w1")]
    nodes = [helper.make_node("Sub", ["obs", "mean"], ["c"]), helper.make_node("Mul", ["c", "inv_std"], ["z"]),
             helper.make_node("Clip", ["z", "lo", "hi"], ["zc"]), helper.make_node("MatMul", ["zc", "w0"], ["h"]),
             helper.make_node("Tanh", ["h"], ["ht"]), helper.make_node("MatMul", ["ht", "w1"], ["y"]),
             helper.make_node("Clip", ["y", "m1", "p1"], ["action"])]
    graph = helper.make_graph(nodes, "policy", [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [None, 12])],
                              [helper.make_tensor_value_info("action", TensorProto.FLOAT, [None, 3])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for k, v in {"pdfs.spec_id": spec_id, "pdfs.dims": json.dumps([12, 16, 3]),
                 "pdfs.obs_mean": json.dumps(mean.tolist()), "pdfs.obs_inv_std": json.dumps(inv_std.tolist()),
                 "pdfs.obs_clip": "10"}.items():
        model.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def telemetry_rows(log: Path) -> int:
    """Telemetry rows a trial log holds so far: 0 while it does not exist or its header is not
    written yet (a trial still starting), for tests that wait on a running trial."""
    from pdfs_host.errors import PdfsError
    from pdfs_host.trial_log import read_log

    try:
        return len(read_log(log).of_kind("tel")) if Path(log).exists() else 0
    except PdfsError:
        return 0


class CliPdfs:
    """`pdfs ARGV` in this process through click's CliRunner, as a test calls it:
    ``pdfs(argv)`` returns the exit status, ``pdfs.readouterr()`` the (out, err) of that run."""

    def __init__(self) -> None:
        self.out = self.err = ""

    def __call__(self, argv: list[str]) -> int:
        from click.testing import CliRunner

        from pdfs_host.cli import pdfs

        res = CliRunner().invoke(pdfs, list(argv), prog_name="pdfs")
        if res.exception is not None and not isinstance(res.exception, SystemExit):
            raise res.exception
        self.out, self.err = res.stdout, res.stderr
        return res.exit_code

    def readouterr(self) -> tuple[str, str]:
        from collections import namedtuple

        out, err, self.out, self.err = self.out, self.err, "", ""
        return namedtuple("Captured", "out err")(out, err)
