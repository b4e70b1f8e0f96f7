"""The C update kernel (ppo/csrc/ppo_step.c) against autograd + torch's own clipping and Adam;
its bits do not depend on the instruction set it was built for; the trainer uses it by
default and falls back to autograd, with a logged warning, where it cannot be built.

Tolerances (float32): the rollout's forward pass (mean, value) atol 1e-6 + rtol 1e-5; gradient
atol 1e-6 + rtol 1e-4 (the sums run in another order than torch's matmuls); ratio, logratio and the losses rtol 1e-5;
parameters after 12 clipped Adam steps atol 1e-6 (one step moves a parameter by up to ~lr =
3e-4); the kernel's tanh within 6 ulp (4e-7 absolute) of the float64 tanh."""

import logging

import numpy as np
import pytest
import torch
from torch import nn

from pdfs_train.config import PPOConfig
from pdfs_train.ppo import ckernel
from pdfs_train.ppo.agent import Adam, Agent
from pdfs_train.ppo.trainer import make_step

try:
    ckernel.load()
except ckernel.CKernelUnavailable as e:  # pragma: no cover - machines without a C compiler
    pytest.skip(f"C kernel unavailable: {e}", allow_module_level=True)

CLIP, ENT, VF, MAXN = 0.2, 0.01, 0.5, 0.5


def _batch(seed=0, B=64):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, 12, generator=g)
    act = torch.randn(B, 3, generator=g)
    old = torch.randn(B, generator=g) - 2.5
    adv = torch.randn(B, generator=g)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    ret = torch.randn(B, generator=g)
    ov = ret + 0.3 * torch.randn(B, generator=g)
    return x, act, old, adv, ret, ov


def _agent(seed=1):
    ag = Agent(gen=torch.Generator().manual_seed(seed))
    with torch.no_grad():  # off the init, so that every term of the loss is active
        ag.theta.add_(0.05 * torch.randn(ag.theta.shape, generator=torch.Generator().manual_seed(seed + 1)))
    return ag


def _flat_autograd_grad(ag: Agent, b, clip_vloss):
    """d loss / d theta through autograd on nn.Sequential modules, in the agent's layout."""
    loss, actor, critic, log_std = ag.loss_autograd(*b, CLIP, ENT, VF, clip_vloss, False)
    H = ag.hidden
    flat = torch.zeros_like(ag.theta)
    g = ag._views(flat)
    g["W1"][:H], g["b1"][:H] = actor[0].weight.grad, actor[0].bias.grad
    g["aW2"][:], g["ab2"][:] = actor[2].weight.grad, actor[2].bias.grad
    g["aW3"][:], g["ab3"][:] = actor[4].weight.grad, actor[4].bias.grad
    g["W1"][H:], g["b1"][H:] = critic[0].weight.grad, critic[0].bias.grad
    g["cW2"][:], g["cb2"][:] = critic[2].weight.grad, critic[2].bias.grad
    g["cW3"][:], g["cb3"][:] = critic[4].weight.grad, critic[4].bias.grad
    g["log_std"][:] = log_std.grad
    return flat


def test_c_forward_equals_torch_forward():
    ag = _agent()
    x = torch.randn(64, 12, generator=torch.Generator().manual_seed(3)) * 2
    mu, v = ckernel.CStep(ag, Adam(ag.theta, 3e-4)).forward(x)
    mu_t, v_t = ag.forward(x)
    assert torch.allclose(mu, mu_t, atol=1e-6, rtol=1e-5) and torch.allclose(v, v_t, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("clip_vloss", [True, False])
def test_c_gradient_and_statistics_equal_autograd(clip_vloss):
    ag = _agent()
    step = ckernel.CStep(ag, Adam(ag.theta, 3e-4))
    b = _batch()
    pg, vl, ratio, logratio = step.grad_stats(*(t.numpy() for t in b), CLIP, ENT, VF, clip_vloss)
    ref = _flat_autograd_grad(ag, b, clip_vloss)
    assert torch.allclose(ag.grad, ref, atol=1e-6, rtol=1e-4), (ag.grad - ref).abs().max()
    ag2 = _agent()
    pg_t, vl_t, ratio_t, logratio_t = ag2.grad_autograd(*b, CLIP, ENT, VF, clip_vloss, False)
    assert np.allclose(ratio, ratio_t.numpy(), rtol=1e-5) and np.allclose(logratio, logratio_t.numpy(), rtol=1e-5, atol=1e-6)
    assert pg == pytest.approx(float(pg_t), rel=1e-5) and vl == pytest.approx(float(vl_t), rel=1e-5)
    assert (np.abs(ratio - 1) > CLIP).any() and (np.abs(ratio - 1) <= CLIP).any()   # both branches ran


def test_c_gradient_at_odd_sizes_equals_autograd():
    """Sizes off the vector widths (hidden 24, batch 37, 5 inputs, 2 actions): the tail paths."""
    ag = Agent(obs_dim=5, act_dim=2, hidden=24, gen=torch.Generator().manual_seed(2))
    with torch.no_grad():
        ag.theta.add_(0.05 * torch.randn(ag.theta.shape, generator=torch.Generator().manual_seed(3)))
    g = torch.Generator().manual_seed(4)
    B = 37
    adv = torch.randn(B, generator=g)
    b = (torch.randn(B, 5, generator=g), torch.randn(B, 2, generator=g), torch.randn(B, generator=g) - 1.5,
         (adv - adv.mean()) / (adv.std() + 1e-8), torch.randn(B, generator=g), torch.randn(B, generator=g))
    mu, v = ckernel.CStep(ag, Adam(ag.theta, 3e-4)).forward(b[0])
    assert torch.allclose(mu, ag.forward(b[0])[0], atol=1e-6, rtol=1e-5)
    ckernel.CStep(ag, Adam(ag.theta, 3e-4)).grad_only(*(t.numpy() for t in b), CLIP, ENT, VF, True)
    ref = _flat_autograd_grad(ag, b, True)
    assert torch.allclose(ag.grad, ref, atol=1e-6, rtol=1e-4), (ag.grad - ref).abs().max()


def test_c_epoch_equals_autograd_clip_and_torch_adam():
    """12 mini-batch steps in one C call == 12 x (autograd, nn.utils.clip_grad_norm_, optim.Adam)."""
    ag = _agent(3)
    ref_agent = _agent(3)
    ref = nn.Parameter(ref_agent.theta.clone())
    opt_ref = torch.optim.Adam([ref], lr=3e-4, eps=1e-5)
    opt = Adam(ag.theta, 3e-4, eps=1e-5)
    step = ckernel.CStep(ag, opt)
    batches = [_batch(10 + i) for i in range(12)]
    stacked = [torch.stack([b[j] for b in batches]).numpy() for j in range(6)]
    norms = []
    for b in batches:
        with torch.no_grad():
            ref_agent.theta.copy_(ref)
        ref.grad = _flat_autograd_grad(ref_agent, b, True)
        norms.append(float(nn.utils.clip_grad_norm_([ref], MAXN)))
        opt_ref.step()
    step.epoch(*stacked, CLIP, ENT, VF, True, MAXN)
    assert max(norms) > MAXN   # clipping was active
    assert opt.t == 12
    assert torch.allclose(ag.theta, ref.detach(), atol=1e-6, rtol=0), (ag.theta - ref.detach()).abs().max()
    assert not torch.equal(ag.theta, _agent(3).theta)
    # torch's Adam moments, too
    st = opt_ref.state[ref]
    assert torch.allclose(opt.m, st["exp_avg"], atol=1e-7, rtol=1e-4)
    assert torch.allclose(opt.v, st["exp_avg_sq"], atol=1e-10, rtol=1e-3)


def test_c_epoch_equals_one_call_per_minibatch():
    """Running k mini-batches in one call is exactly k single-step calls (bit for bit)."""
    a1, a2 = _agent(5), _agent(5)
    s1, s2 = ckernel.CStep(a1, Adam(a1.theta, 3e-4)), ckernel.CStep(a2, Adam(a2.theta, 3e-4))
    batches = [[t.numpy() for t in _batch(20 + i, B=32)] for i in range(5)]
    s1.epoch(*[np.stack([b[j] for b in batches]) for j in range(6)], CLIP, ENT, VF, True, MAXN)
    for b in batches:
        s2.step(*b, CLIP, ENT, VF, True, MAXN)
    assert torch.equal(a1.theta, a2.theta) and torch.equal(s1.opt.v, s2.opt.v)


def test_c_kernel_bits_do_not_depend_on_the_instruction_set(tmp_path):
    """The -march=native build and the compiler's baseline build give identical parameters."""
    base = ckernel.open_library(ckernel.build(native=False, root=tmp_path))
    a1, a2 = _agent(7), _agent(7)
    s1 = ckernel.CStep(a1, Adam(a1.theta, 3e-4))
    s2 = ckernel.CStep(a2, Adam(a2.theta, 3e-4), lib=base)
    batches = [[t.numpy() for t in _batch(30 + i)] for i in range(4)]
    stacked = [np.stack([b[j] for b in batches]) for j in range(6)]
    s1.epoch(*stacked, CLIP, ENT, VF, True, MAXN)
    s2.epoch(*stacked, CLIP, ENT, VF, True, MAXN)
    assert torch.equal(a1.theta, a2.theta)


def test_c_tanh_accuracy():
    x = np.concatenate([np.linspace(-10, 10, 200001, dtype=np.float32), np.float32([0, 1e-30, -3e-4, 5e-4, 9, 20, -20])])
    ref = np.tanh(x.astype(np.float64))
    y = ckernel.tanh(x)
    ulp = np.spacing(np.abs(ref).astype(np.float32)).astype(np.float64)
    assert np.all(np.abs(y - ref) <= 6 * ulp), float(np.max(np.abs(y - ref) / ulp))
    assert np.abs(y - ref).max() < 4e-7 and np.all(np.abs(y) <= 1)


def test_trainer_default_is_c_and_falls_back_to_autograd_with_a_warning(monkeypatch, tmp_path, caplog):
    assert PPOConfig().kernel == "c"
    ag = Agent(gen=torch.Generator().manual_seed(0))
    assert make_step(ag, Adam(ag.theta, 3e-4), "c")[0] == "c"
    monkeypatch.setattr(ckernel, "_lib", None)
    monkeypatch.setenv("PDFS_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with caplog.at_level(logging.WARNING, logger="pdfs_train.ppo.trainer"):
        name, step = make_step(ag, Adam(ag.theta, 3e-4), "c")
    assert name == "autograd" and step is None
    assert any("C update kernel unavailable" in r.getMessage() and "no-such-cc" in r.getMessage() for r in caplog.records)
    with pytest.raises(ValueError, match="unknown PPO kernel"):
        make_step(ag, Adam(ag.theta, 3e-4), "fortran")
