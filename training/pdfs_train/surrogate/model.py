"""Residual MLP (paper Table 1, appendix A) and the plain-MLP ablation.

    h0 = x W0 + b0
    hi = h(i-1) + Dropout(SiLU(LN(h(i-1) Wi + bi)))     i = 1..n
    dŝ = hn Wout + bout

Table 1: n = 3, d_h = 256, SiLU, LayerNorm (eps 1e-5), dropout 0.1. The plain MLP is the
same stack without the skip connections (Table 7, "No residuals").
"""

from __future__ import annotations

import torch
from torch import nn


class _Block(nn.Module):
    def __init__(self, d: int, dropout: float, eps: float, residual: bool):
        super().__init__()
        self.lin = nn.Linear(d, d)
        self.ln = nn.LayerNorm(d, eps=eps)
        self.act = nn.SiLU()
        self.drop = nn.Dropout(dropout)
        self.residual = residual

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        y = self.drop(self.act(self.ln(self.lin(h))))
        return h + y if self.residual else y


class ResidualMLP(nn.Module):
    def __init__(self, d_in: int, d_out: int, hidden: int = 256, depth: int = 3,
                 dropout: float = 0.1, ln_eps: float = 1e-5, residual: bool = True):
        super().__init__()
        self.d_in, self.d_out = d_in, d_out
        self.inp = nn.Linear(d_in, hidden)
        self.blocks = nn.ModuleList(_Block(hidden, dropout, ln_eps, residual) for _ in range(depth))
        self.out = nn.Linear(hidden, d_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.inp(x)
        for b in self.blocks:
            h = b(h)
        return self.out(h)


def mixed_loss(pred: torch.Tensor, target: torch.Tensor, w_mse: float = 0.7, w_mae: float = 0.3) -> torch.Tensor:
    """Paper eq. 9 / appendix A: w_mse * mean ||e||_2^2 + w_mae * mean ||e||_1 (per sample
    norms over the output dimensions, averaged over the batch)."""
    e = pred - target
    return w_mse * e.pow(2).sum(-1).mean() + w_mae * e.abs().sum(-1).mean()
