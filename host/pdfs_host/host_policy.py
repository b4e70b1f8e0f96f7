"""The float ONNX policy on the host, for ``pdfs trial --mode host``.

The graph takes raw ``obs_v1`` features (``obs`` float32 [N, 12]) and contains the
normalisation (Sub, Mul, Clip) and the final Clip(-1, 1) (docs/contracts.md section 6); the
normalisation constants and the spec are read from the ONNX ``metadata_props`` only to
check the file and to record them in the trial log.

Which file: ``$PDFS_HOST_POLICY`` when set, else the shipped ``models/policy.onnx``.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from pdfs_host.errors import PdfsError

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_POLICY = REPO_ROOT / "models" / "policy.onnx"


def default_policy_path() -> Path:
    env = os.environ.get("PDFS_HOST_POLICY")
    return Path(env) if env else DEFAULT_POLICY


class HostPolicy:
    def __init__(self, path: str | Path | None = None) -> None:
        import onnxruntime as ort

        self.path = Path(path) if path is not None else default_policy_path()
        if not self.path.exists():
            raise PdfsError(f"host policy {self.path} does not exist",
                            hint="export one with `pdfs export`, or point $PDFS_HOST_POLICY at a policy.onnx")
        data = self.path.read_bytes()
        self.sha256 = hashlib.sha256(data).hexdigest()
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        try:
            self._sess = ort.InferenceSession(data, sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own types
            raise PdfsError(f"host policy {self.path} does not load: {exc}",
                            hint="pass the policy.onnx written by `pdfs export`") from None
        meta = self._sess.get_modelmeta().custom_metadata_map
        self.metadata = dict(meta)
        self.spec_id = meta.get("pdfs.spec_id")
        try:
            self.dims = tuple(json.loads(meta["pdfs.dims"])) if "pdfs.dims" in meta else None
            self.obs_mean = json.loads(meta["pdfs.obs_mean"]) if "pdfs.obs_mean" in meta else None
            self.obs_inv_std = json.loads(meta["pdfs.obs_inv_std"]) if "pdfs.obs_inv_std" in meta else None
            self.obs_clip = float(meta["pdfs.obs_clip"]) if "pdfs.obs_clip" in meta else None
        except (ValueError, TypeError) as exc:
            raise PdfsError(f"host policy {self.path} has malformed pdfs metadata: {exc}",
                            hint="re-export it with `pdfs export`") from None
        inputs = self._sess.get_inputs()
        outputs = self._sess.get_outputs()
        if [i.name for i in inputs] != ["obs"] or "action" not in [o.name for o in outputs]:
            raise PdfsError(f"host policy {self.path} has inputs {[i.name for i in inputs]} and outputs "
                            f"{[o.name for o in outputs]}, expected obs -> action",
                            hint="pass the policy.onnx written by `pdfs export`")
        if self.spec_id is None:
            raise PdfsError(f"host policy {self.path} carries no pdfs.spec_id metadata",
                            hint="pass the policy.onnx written by `pdfs export`")

    def check_board(self, spec_id: str, dims: tuple[int, ...]) -> None:
        if self.spec_id != spec_id:
            raise PdfsError(f"host policy {self.path} is for observation spec {self.spec_id!r}, "
                            f"the board computes {spec_id!r}",
                            hint="use a policy exported for the board's spec")
        if self.dims is not None and (self.dims[0], self.dims[-1]) != (dims[0], dims[-1]):
            raise PdfsError(f"host policy {self.path} maps {self.dims[0]} -> {self.dims[-1]}, "
                            f"the board sends {dims[0]} features and takes {dims[-1]} actions",
                            hint="use a policy exported for the board's spec")

    def act(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32).reshape(1, -1)
        (a,) = self._sess.run(["action"], {"obs": x})
        return np.clip(np.asarray(a, dtype=np.float32).reshape(-1), -1.0, 1.0)
