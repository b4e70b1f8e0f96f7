"""Mode classifier, residual MLP (Table 1 shape), loss, metrics, and that the training
loop learns a known synthetic residual."""

import numpy as np
import pytest
import torch

from pdfs_train.config import SurrogateConfig
from pdfs_train.surrogate.metrics import mae_scaled, r2_per_dim, r2_score
from pdfs_train.surrogate.model import ResidualMLP, mixed_loss
from pdfs_train.surrogate.modes import CONST, DOWN, UP, classify
from pdfs_train.surrogate.partitioned import Expert, Surrogate, ZScore
from pdfs_train.surrogate.train import fit_expert


def test_classifier_by_frequency_change_with_tolerance():
    prev = np.array([[0.0, 0.0, 0.0]] * 6, np.float32)
    cur = np.array([[0.0, 1.0, -1.0], [0.05, 0, 0], [0.051, 0, 0], [-0.05, 0, 0], [-0.2, 0, 0], [1.0, 0, 0]], np.float32)
    assert classify(cur, prev, 0.05).tolist() == [CONST, CONST, UP, CONST, DOWN, UP]
    # torch gives the same
    assert classify(torch.as_tensor(cur), torch.as_tensor(prev), 0.05).tolist() == [CONST, CONST, UP, CONST, DOWN, UP]
    with pytest.raises(ValueError):
        classify(cur[:, :2], prev[:, :2])
    with pytest.raises(ValueError):
        classify(cur, prev, 0.0)


def test_residual_mlp_is_table1():
    net = ResidualMLP(14, 11)
    assert net.inp.out_features == 256 and len(net.blocks) == 3
    b = net.blocks[0]
    assert isinstance(b.act, torch.nn.SiLU) and b.ln.eps == 1e-5 and b.drop.p == 0.1 and b.residual
    # h_i = h_(i-1) + Dropout(SiLU(LN(h W + b))): zeroing a block's Linear leaves a skip only
    net.eval()
    with torch.no_grad():
        for blk in net.blocks:
            blk.lin.weight.zero_(); blk.lin.bias.zero_(); blk.ln.bias.zero_()
    x = torch.randn(5, 14)
    assert torch.allclose(net(x), net.out(net.inp(x)), atol=1e-6)   # SiLU(LN(0)) = SiLU(0) = 0


def test_mixed_loss_known_answer():
    pred = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    tgt = torch.tensor([[0.0, 0.0], [0.0, 1.0]])
    # per-sample ||e||^2 = 5, 1 -> mean 3; ||e||_1 = 3, 1 -> mean 2; 0.7*3 + 0.3*2 = 2.7
    assert float(mixed_loss(pred, tgt)) == pytest.approx(2.7)


def test_r2_and_mae_known_answers():
    y = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 1e-12]])
    yhat = np.array([[1.0, 5.0], [2.5, 5.0], [2.5, 5.0]])
    per = r2_per_dim(y, yhat)
    assert per[0] == pytest.approx(1 - 0.5 / 2.0)
    assert per[1] is None                      # no variance: left out
    assert r2_score(y, yhat) == pytest.approx(0.75)
    assert mae_scaled(y[:, :1], yhat[:, :1]) == pytest.approx((0 + 0.5 + 0.5) / 3 / np.std([1, 2, 3]))


def test_training_learns_a_known_residual_and_routing_is_exact():
    rng = np.random.default_rng(0)
    n = 1500
    x = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
    y = np.stack([np.sin(2 * x[:, 0]) + x[:, 1] * x[:, 2], 0.5 * x[:, 3] ** 2 - x[:, 0]], 1).astype(np.float32)
    cfg = SurrogateConfig(hidden=64, depth=3, dropout=0.0, max_epochs=40, patience=40, batch_size=64)
    fr = fit_expert(x[:1200], y[:1200], x[1200:], y[1200:], cfg, torch.Generator().manual_seed(0))
    pred = fr.expert(torch.as_tensor(x[1200:])).detach().numpy()
    assert r2_score(y[1200:], pred) > 0.95
    assert fr.history[-1][0] < fr.history[0][0] / 3          # training loss fell
    # a partitioned model routes each row to its own expert; the fast path equals the reference
    other = [Expert(ResidualMLP(4, 2, 64, 3, 0.0), ZScore(torch.zeros(4), torch.ones(4)), ZScore(torch.zeros(2), torch.ones(2)))
             for _ in range(2)]
    sur = Surrogate([fr.expert, other[0], other[1]], "partitioned", 2, 0.05)
    mode = torch.as_tensor(rng.integers(0, 3, 300))
    xt = torch.as_tensor(x[:300])
    ref = sur.predict(xt, mode)
    for m in range(3):
        sel = mode == m
        assert torch.allclose(ref[sel], sur.experts[m](xt[sel]).detach(), atol=1e-6)
    assert torch.allclose(sur.predict_routed(xt, mode), ref, atol=1e-5)
    big = torch.as_tensor(rng.uniform(-1, 1, (2000, 4)).astype(np.float32))
    bm = torch.as_tensor(rng.integers(0, 3, 2000))
    assert torch.allclose(sur.predict_routed(big, bm), sur.predict(big, bm), atol=1e-5)
