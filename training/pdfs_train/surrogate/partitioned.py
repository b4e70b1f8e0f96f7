"""Partitioned surrogate: three residual MLPs routed by the mode classifier (paper eq. 5).

A `Surrogate` maps raw inputs x = [s_t, a_t-1, a_t] to the raw increment
[s_t+1 - s_t, pose increment in the start body frame] (layout: `pdfs_train.dataset`). Each
expert carries its own z-score statistics for inputs and outputs (per-mode normalisation,
appendix A). A global model is the same object with one expert for all modes (`kind="global_*"`).

For the environments, `fast_experts()` folds each expert's normalisation into its first and
last Linear layers (exact up to float rounding), and `predict_routed` routes each row to its
expert only (cost about one expert per sample, not three).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pdfs_train.surrogate.model import ResidualMLP
from pdfs_train.surrogate.modes import MODE_NAMES, classify

SURROGATE_FORMAT = "pdfs-surrogate-1"


@dataclass
class ZScore:
    mean: torch.Tensor
    std: torch.Tensor

    @classmethod
    def fit(cls, x: np.ndarray | torch.Tensor, min_std: float = 1e-6) -> "ZScore":
        x = torch.as_tensor(np.asarray(x), dtype=torch.float64)
        sd = x.std(0, unbiased=False)
        sd = torch.where(sd > min_std, sd, torch.ones_like(sd))
        return cls(x.mean(0).float(), sd.float())

    def fwd(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def inv(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.std + self.mean

    def state(self) -> dict:
        return {"mean": self.mean.clone(), "std": self.std.clone()}


class Expert(nn.Module):
    """One network with its input and output z-scores."""

    def __init__(self, net: ResidualMLP, x_norm: ZScore, y_norm: ZScore):
        super().__init__()
        self.net = net
        self.x_norm = x_norm
        self.y_norm = y_norm

    def forward(self, x_raw: torch.Tensor) -> torch.Tensor:
        return self.y_norm.inv(self.net(self.x_norm.fwd(x_raw)))

    def folded(self) -> ResidualMLP:
        """A copy of the network in eval mode with the z-scores folded into inp/out."""
        net = copy.deepcopy(self.net).eval()
        with torch.no_grad():
            inv = 1.0 / self.x_norm.std
            w = net.inp.weight * inv[None, :]
            net.inp.bias.copy_(net.inp.bias - w @ self.x_norm.mean)
            net.inp.weight.copy_(w)
            net.out.weight.copy_(net.out.weight * self.y_norm.std[:, None])
            net.out.bias.copy_(net.out.bias * self.y_norm.std + self.y_norm.mean)
        for p in net.parameters():
            p.requires_grad_(False)
        return net


class Surrogate:
    """Partitioned (3 experts) or global (1 expert) cycle-level dynamics model."""

    def __init__(self, experts: list[Expert], kind: str, n_state: int, mode_tol: float,
                 meta: dict | None = None, state_lo: torch.Tensor | None = None,
                 state_hi: torch.Tensor | None = None):
        if kind == "partitioned" and len(experts) != 3:
            raise ValueError("a partitioned surrogate needs 3 experts (const, up, down)")
        self.experts = experts
        self.kind = kind
        self.n_state = n_state
        self.mode_tol = mode_tol
        self.meta = meta or {}
        self.state_lo = state_lo
        self.state_hi = state_hi
        self._fast: list[ResidualMLP] | None = None
        self._router: StackedExperts | None = None

    @property
    def partitioned(self) -> bool:
        return len(self.experts) == 3

    def eval(self) -> "Surrogate":
        for e in self.experts:
            e.eval()
        return self

    def modes(self, a_t, a_prev):
        return classify(a_t, a_prev, self.mode_tol)

    @torch.no_grad()
    def predict(self, x_raw: torch.Tensor, mode: torch.Tensor) -> torch.Tensor:
        """Reference path: raw increments for raw inputs (eval mode, routed)."""
        self.eval()
        if not self.partitioned:
            return self.experts[0](x_raw)
        out = torch.empty(x_raw.shape[0], self.experts[0].net.d_out, dtype=x_raw.dtype)
        for m, e in enumerate(self.experts):
            idx = (mode == m).nonzero(as_tuple=True)[0]
            if idx.numel():
                out[idx] = e(x_raw[idx])
        return out

    def fast_experts(self) -> list[ResidualMLP]:
        if self._fast is None:
            self._fast = [e.folded() for e in self.experts]
        return self._fast

    def router(self) -> "StackedExperts":
        if self._router is None:
            self._router = StackedExperts(self.fast_experts())
        return self._router

    def predict_routed(self, x_raw: torch.Tensor, mode: torch.Tensor) -> torch.Tensor:
        """Fast path for the environments (folded normalisation, per-mode routing)."""
        return self.router()(x_raw, mode if self.partitioned else None)

    # ---- persistence ------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "format": SURROGATE_FORMAT,
            "kind": self.kind,
            "n_state": self.n_state,
            "mode_tol": self.mode_tol,
            "meta": self.meta,
            "state_lo": None if self.state_lo is None else self.state_lo.clone(),
            "state_hi": None if self.state_hi is None else self.state_hi.clone(),
            "experts": [
                {"net": e.net.state_dict(), "x_norm": e.x_norm.state(), "y_norm": e.y_norm.state(),
                 "arch": {"d_in": e.net.d_in, "d_out": e.net.d_out, "hidden": e.net.inp.out_features,
                          "depth": len(e.net.blocks), "residual": e.net.blocks[0].residual,
                          "dropout": e.net.blocks[0].drop.p, "ln_eps": e.net.blocks[0].ln.eps}}
                for e in self.experts],
        }

    def save(self, path) -> None:
        torch.save(self.state_dict(), path)

    @classmethod
    def load(cls, path) -> "Surrogate":
        d = torch.load(path, map_location="cpu", weights_only=False)
        if not isinstance(d, dict) or d.get("format") != SURROGATE_FORMAT:
            raise ValueError(f"{path} is not a surrogate checkpoint ({SURROGATE_FORMAT})")
        experts = []
        for ed in d["experts"]:
            a = ed["arch"]
            net = ResidualMLP(a["d_in"], a["d_out"], a["hidden"], a["depth"], a["dropout"], a["ln_eps"], a["residual"])
            net.load_state_dict(ed["net"])
            experts.append(Expert(net, ZScore(**ed["x_norm"]), ZScore(**ed["y_norm"])))
        return cls(experts, d["kind"], d["n_state"], d["mode_tol"], d["meta"], d["state_lo"], d["state_hi"]).eval()


class StackedExperts:
    """Inference for 1 or 3 folded experts on raw tensors (no nn.Module dispatch).

    Rows are routed to their mode's expert. Small batches (<= `bmm_max` rows per expert) run
    all experts in one batched matmul per layer over row groups padded to the largest group
    (few kernel calls, where per-call overhead dominates); larger ones run expert by expert on
    exactly their rows (no padding work). Both compute the same function."""

    def __init__(self, nets: list[ResidualMLP], bmm_max: int = 384):
        self.k = len(nets)
        self.bmm_max = bmm_max
        self.depth = len(nets[0].blocks)
        self.eps = nets[0].blocks[0].ln.eps
        self.residual = nets[0].blocks[0].residual
        st = lambda f: torch.stack([f(n) for n in nets]).contiguous()  # noqa: E731
        self.w_in = st(lambda n: n.inp.weight.t())               # (k, d_in, H)
        self.b_in = st(lambda n: n.inp.bias[None])               # (k, 1, H)
        self.w = [st(lambda n, i=i: n.blocks[i].lin.weight.t()) for i in range(self.depth)]
        self.b = [st(lambda n, i=i: n.blocks[i].lin.bias[None]) for i in range(self.depth)]
        self.g = [st(lambda n, i=i: n.blocks[i].ln.weight[None]) for i in range(self.depth)]
        self.beta = [st(lambda n, i=i: n.blocks[i].ln.bias[None]) for i in range(self.depth)]
        self.w_out = st(lambda n: n.out.weight.t())               # (k, H, d_out)
        self.b_out = st(lambda n: n.out.bias[None])
        self.H = self.w_in.shape[2]
        self.d_out = self.w_out.shape[2]

    def _mlp(self, x: torch.Tensor, e) -> torch.Tensor:
        """x (k', n, d_in) through experts e (a slice)."""
        h = torch.baddbmm(self.b_in[e], x, self.w_in[e])
        for i in range(self.depth):
            y = torch.baddbmm(self.b[i][e], h, self.w[i][e])
            y = torch.layer_norm(y, (self.H,), None, None, self.eps)
            y = torch.nn.functional.silu(torch.addcmul(self.beta[i][e], y, self.g[i][e]))
            h = h + y if self.residual else y
        return torch.baddbmm(self.b_out[e], h, self.w_out[e])

    @torch.no_grad()
    def __call__(self, x: torch.Tensor, mode: torch.Tensor | None) -> torch.Tensor:
        if self.k == 1 or mode is None:
            return self._mlp(x[None], slice(0, 1))[0]
        rows = [(mode == m).nonzero(as_tuple=True)[0] for m in range(self.k)]
        counts = [int(r.numel()) for r in rows]
        out = torch.empty(x.shape[0], self.d_out, dtype=x.dtype)
        if max(counts) <= self.bmm_max:
            nmax = max(counts)
            idx = torch.zeros(self.k, nmax, dtype=torch.long)
            for m, r in enumerate(rows):
                idx[m, :counts[m]] = r
            y = self._mlp(x[idx], slice(None))
            for m, r in enumerate(rows):
                if counts[m]:
                    out[r] = y[m, :counts[m]]
            return out
        for m, r in enumerate(rows):
            if counts[m]:
                out[r] = self._mlp(x[r][None], slice(m, m + 1))[0]
        return out


def integrate_pose(pose: torch.Tensor, dpose_body: torch.Tensor) -> torch.Tensor:
    """pose (N, 3) = (x, y, yaw) world; dpose_body (N, 3) = (dx, dy) in the start body frame
    and dyaw. Returns the new pose (yaw wrapped to (-pi, pi])."""
    c, s = torch.cos(pose[:, 2]), torch.sin(pose[:, 2])
    x = pose[:, 0] + c * dpose_body[:, 0] - s * dpose_body[:, 1]
    y = pose[:, 1] + s * dpose_body[:, 0] + c * dpose_body[:, 1]
    yaw = pose[:, 2] + dpose_body[:, 2]
    yaw = torch.atan2(torch.sin(yaw), torch.cos(yaw))
    return torch.stack([x, y, yaw], 1)


__all__ = ["Surrogate", "Expert", "ZScore", "integrate_pose", "MODE_NAMES", "SURROGATE_FORMAT"]
