"""The two forms of the PPO update that stay (docs/training.md, PPO): the C kernel's gradient
equals autograd's with and without the clipped value loss and the per-mini-batch advantage
normalisation; the autograd path (gradient, global-norm clipping, Adam), the trainer's
fallback, equals the C kernel step for step; its clipping and Adam equal torch's
(clip_grad_norm_, optim.Adam)."""

import pytest
import torch
from torch import nn

from pdfs_train.ppo import ckernel
from pdfs_train.ppo.agent import Adam, Agent, clip_grad_norm_

try:
    ckernel.load()
except ckernel.CKernelUnavailable as e:  # pragma: no cover - machines without a C compiler
    pytest.skip(f"C kernel unavailable: {e}", allow_module_level=True)


def _batch(seed=0, B=64):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, 12, generator=g)
    act = torch.randn(B, 3, generator=g)
    old = torch.randn(B, generator=g) - 2.5
    adv = torch.randn(B, generator=g)
    ret = torch.randn(B, generator=g)
    ov = ret + 0.3 * torch.randn(B, generator=g)
    return x, act, old, adv, ret, ov


@pytest.mark.parametrize("clip_vloss", [True, False])
@pytest.mark.parametrize("norm_adv", [True, False])
def test_c_gradient_equals_autograd(clip_vloss, norm_adv):
    ag = Agent(gen=torch.Generator().manual_seed(1))
    with torch.no_grad():  # move off the init so that every term is active
        ag.theta.add_(0.05 * torch.randn(ag.theta.shape, generator=torch.Generator().manual_seed(2)))
    b = _batch()
    x, act, old, adv, ret, ov = b
    # the C kernel takes normalised advantages (the trainer normalises per mini-batch first)
    adv_c = Agent.normalize_minibatch_adv(adv[None])[0] if norm_adv else adv
    ckernel.CStep(ag, Adam(ag.theta, 3e-4)).grad_only(*(t.numpy() for t in (x, act, old, adv_c, ret, ov)),
                                                      0.2, 0.01, 0.5, clip_vloss)
    loss, actor, critic, log_std = ag.loss_autograd(*b, 0.2, 0.01, 0.5, clip_vloss, norm_adv)
    H = ag.hidden
    pairs = [(ag.g["W1"][:H], actor[0].weight.grad), (ag.g["b1"][:H], actor[0].bias.grad),
             (ag.g["aW2"], actor[2].weight.grad), (ag.g["ab2"], actor[2].bias.grad),
             (ag.g["aW3"], actor[4].weight.grad), (ag.g["ab3"], actor[4].bias.grad),
             (ag.g["W1"][H:], critic[0].weight.grad), (ag.g["b1"][H:], critic[0].bias.grad),
             (ag.g["cW2"], critic[2].weight.grad), (ag.g["cb2"], critic[2].bias.grad),
             (ag.g["cW3"], critic[4].weight.grad), (ag.g["cb3"], critic[4].bias.grad),
             (ag.g["log_std"], log_std.grad)]
    for mine, ref in pairs:
        assert torch.allclose(mine, ref, atol=1e-6, rtol=1e-4), (mine - ref).abs().max()
    # the clipped branch was exercised
    ratio = (torch.distributions.Normal(actor(b[0]), log_std.exp()).log_prob(b[1]).sum(1) - b[2]).exp()
    assert ((ratio - 1).abs() > 0.2).any()


def test_adam_and_clip_equal_torch():
    g = torch.Generator().manual_seed(0)
    theta = torch.randn(50, generator=g)
    ref = nn.Parameter(theta.clone())
    opt_ref = torch.optim.Adam([ref], lr=3e-4, eps=1e-5)
    mine = Adam(theta, 3e-4, eps=1e-5)
    for _ in range(5):
        grad = torch.randn(50, generator=g) * 3
        ref.grad = grad.clone()
        nn.utils.clip_grad_norm_([ref], 0.5)
        opt_ref.step()
        gm = grad.clone()
        clip_grad_norm_(gm, 0.5)
        mine.step(gm)
    assert torch.allclose(theta, ref.detach(), atol=1e-7)


def test_autograd_path_equals_c_kernel():
    a1 = Agent(gen=torch.Generator().manual_seed(4))
    a2 = Agent(gen=torch.Generator().manual_seed(4))
    o1, o2 = Adam(a1.theta, 3e-4), Adam(a2.theta, 3e-4)
    cs = ckernel.CStep(a2, o2)
    for i in range(10):
        x, act, old, adv, ret, ov = _batch(i)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        a1.grad_autograd(x, act, old, adv, ret, ov, 0.2, 0.01, 0.5, True, False)
        clip_grad_norm_(a1.grad, 0.5)
        o1.step(a1.grad)
        cs.step(x.numpy(), act.numpy(), old.numpy(), adv.numpy(), ret.numpy(), ov.numpy(), 0.2, 0.01, 0.5, True, 0.5)
    assert torch.allclose(a1.theta, a2.theta, atol=1e-6)
    assert o1.t == o2.t == 10


def test_actor_module_is_the_contract_shape_and_same_function():
    ag = Agent(gen=torch.Generator().manual_seed(0))
    actor = ag.actor_module()
    assert [type(m).__name__ for m in actor] == ["Linear", "Tanh", "Linear", "Tanh", "Linear"]
    assert sorted(actor.state_dict()) == ["0.bias", "0.weight", "2.bias", "2.weight", "4.bias", "4.weight"]
    x = torch.randn(7, 12)
    assert torch.allclose(actor(x), ag.mean_action(x), atol=1e-6)
    b = Agent(gen=torch.Generator().manual_seed(9))
    b.load_modules(actor.state_dict(), ag.critic_module().state_dict(), ag.p["log_std"])
    assert torch.equal(b.theta, ag.theta)
