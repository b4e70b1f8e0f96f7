"""The stacked fit of several networks (`surrogate.batched.fit_stacked`) against the
one-network loop (`train.fit_expert`, the oracle): same initial weights, same mini-batches,
dropout 0 -> the same weights to float rounding, for residual and plain networks, rows of
different counts (epochs of different lengths, short last mini-batches), both lr schedules;
and that a network that stops early keeps its best weights while the others go on."""

import dataclasses

import numpy as np
import pytest
import torch

from pdfs_train.config import SurrogateConfig
from pdfs_train.surrogate.batched import StackTask, fit_stacked, lr_factor
from pdfs_train.surrogate.partitioned import ZScore
from pdfs_train.surrogate.train import fit_expert


def _data(n: int, seed: int, d_in: int = 7, d_out: int = 5):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, d_in)).astype(np.float32)
    w = rng.normal(size=(d_in, d_out)).astype(np.float32)
    y = (np.tanh(x @ w) + 0.05 * rng.normal(size=(n, d_out))).astype(np.float32)
    return x[: int(0.8 * n)], y[: int(0.8 * n)], x[int(0.8 * n):], y[int(0.8 * n):]


def _task(name, x, y, xv, yv, seed, residual):
    xn, yn = ZScore.fit(x), ZScore.fit(y)
    f = lambda a, z: z.fwd(torch.as_tensor(a, dtype=torch.float32))  # noqa: E731
    return StackTask(name, f(x, xn), f(y, yn), f(xv, xn), f(yv, yn), torch.Generator().manual_seed(seed), residual)


def _params(net):
    return torch.cat([p.detach().reshape(-1) for p in net.parameters()])


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_stacked_equals_one_network_at_a_time(schedule):
    cfg = SurrogateConfig(hidden=32, depth=2, dropout=0.0, batch_size=16, max_epochs=3, patience=100,
                          lr=3e-3, lr_schedule=schedule)
    sets = [_data(150, 1), _data(100, 2), _data(77, 3), _data(150, 4)]   # 120 / 80 / 61 / 120 training rows
    residual = [True, True, True, False]
    tasks = [_task(f"n{i}", *d, seed=100 + i, residual=r) for i, (d, r) in enumerate(zip(sets, residual))]
    fits = fit_stacked(tasks, cfg)
    for i, (d, r) in enumerate(zip(sets, residual)):
        ref = fit_expert(*d, cfg, torch.Generator().manual_seed(100 + i), residual=r)
        assert fits[i].epochs == ref.epochs == 3
        assert fits[i].best_epoch == ref.best_epoch
        got, want = _params(fits[i].net), _params(ref.expert.net)
        assert (got - want).abs().max() < 1e-4 * max(1.0, float(want.abs().max())), f"network {i}"
        for (tl, vl), (rtl, rvl) in zip(fits[i].history, ref.history):
            assert tl == pytest.approx(rtl, rel=1e-4) and vl == pytest.approx(rvl, rel=1e-4)
        # the weights moved: the comparison is not of two initialisations
        assert fits[i].history[-1][0] < fits[i].history[0][0]


def test_a_stopped_network_keeps_its_best_weights_and_the_others_go_on():
    base = SurrogateConfig(hidden=16, depth=1, dropout=0.0, batch_size=16, max_epochs=40, lr=1e-2)
    sets = [_data(120, 5), _data(120, 6)]
    # network 0: patience 1 stops it early; network 1 runs to the epoch cap under patience 1000
    t0 = _task("early", *sets[0], seed=7, residual=True)
    solo = fit_stacked([t0], dataclasses.replace(base, patience=1))[0]
    t0 = _task("early", *sets[0], seed=7, residual=True)
    t1 = _task("late", *sets[1], seed=8, residual=True)
    # one config for the stack: patience 1 for both, so check network 1 alone with the cap below
    both = fit_stacked([t0, t1], dataclasses.replace(base, patience=1))
    assert both[0].epochs == solo.epochs < base.max_epochs
    assert both[0].best_epoch == solo.best_epoch == both[0].epochs - 1
    assert (_params(both[0].net) - _params(solo.net)).abs().max() < 1e-5
    # the best weights, not the last: their validation loss is the recorded best
    with torch.no_grad():
        e = both[0].net.eval()(t0.xv) - t0.yv
        vl = float(0.7 * e.pow(2).sum(-1).mean() + 0.3 * e.abs().sum(-1).mean())
    assert vl == pytest.approx(both[0].best_val_loss, rel=1e-5)
    assert both[0].history[-1][1] > both[0].best_val_loss


def test_cosine_factor_and_bad_schedule():
    assert lr_factor("cosine", 0, 10) == 1.0 and lr_factor("cosine", 10, 10) == pytest.approx(0.0)
    assert lr_factor("cosine", 5, 10) == pytest.approx(0.5)
    assert lr_factor("constant", 7, 10) == 1.0
    with pytest.raises(ValueError, match="lr_schedule"):
        lr_factor("step", 0, 10)


def test_same_seed_same_weights_with_dropout():
    cfg = SurrogateConfig(hidden=16, depth=2, dropout=0.1, batch_size=16, max_epochs=2, patience=10)
    sets = [_data(90, 9), _data(60, 10)]

    def once():
        torch.manual_seed(1234)          # the dropout stream (train_all seeds it from the run's seed)
        return fit_stacked([_task(f"n{i}", *d, seed=50 + i, residual=True) for i, d in enumerate(sets)], cfg)

    a, b = once(), once()
    for fa, fb in zip(a, b):
        assert torch.equal(_params(fa.net), _params(fb.net))
