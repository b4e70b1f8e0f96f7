"""Gaussian PPO actor-critic on one flat parameter buffer, and the PPO loss through autograd.

Networks (contracts.md 6): actor `Linear(12,64) Tanh Linear(64,64) Tanh Linear(64,3)` giving
the action mean; a state-independent `log_std` (3); critic of the same shape with one output.
Initialisation as CleanRL: orthogonal, gain sqrt(2) for hidden layers, 0.01 for the actor
output, 1 for the critic output, zero biases.

All parameters live in one flat tensor `theta` (views give each weight), the layout the C
update kernel (ckernel.py, csrc/ppo_step.c) works on in place; `Adam` holds the moments it
updates. `grad_autograd` is the CleanRL PPO loss (clipped surrogate, optionally clipped value
loss, entropy bonus) through autograd on ordinary `nn.Sequential` modules with the same
weights: the oracle the C kernel is tested against (tests/training/test_ppo_ckernel.py), and
the trainer's slow path where the C kernel cannot be built (docs/training.md, PPO).
`actor_module()` / `critic_module()` return those modules (checkpoints, export).
"""

from __future__ import annotations

import math

import torch
from torch import nn

LOG_2PI = math.log(2.0 * math.pi)


class Agent:
    def __init__(self, obs_dim: int = 12, act_dim: int = 3, hidden: int = 64,
                 init_log_std: float = 0.0, gen: torch.Generator | None = None):
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, hidden
        H, O, A = hidden, obs_dim, act_dim
        shapes = [
            ("W1", (2 * H, O)), ("b1", (2 * H,)),          # rows 0..H-1 actor, H..2H-1 critic
            ("aW2", (H, H)), ("ab2", (H,)), ("aW3", (A, H)), ("ab3", (A,)),
            ("cW2", (H, H)), ("cb2", (H,)), ("cW3", (1, H)), ("cb3", (1,)),
            ("log_std", (A,)),
        ]
        self._shapes = shapes
        n = sum(math.prod(s) for _, s in shapes)
        self.theta = torch.zeros(n)
        self.grad = torch.zeros(n)
        self.p = self._views(self.theta)
        self.g = self._views(self.grad)
        self._init(init_log_std, gen)

    def _views(self, flat: torch.Tensor) -> dict[str, torch.Tensor]:
        out, i = {}, 0
        for name, s in self._shapes:
            k = math.prod(s)
            out[name] = flat[i:i + k].view(s)
            i += k
        return out

    def _init(self, init_log_std: float, gen: torch.Generator | None) -> None:
        H = self.hidden
        p = self.p
        with torch.no_grad():
            w = torch.empty(H, self.obs_dim)
            nn.init.orthogonal_(w, math.sqrt(2), generator=gen); p["W1"][:H] = w
            nn.init.orthogonal_(p["aW2"], math.sqrt(2), generator=gen)
            nn.init.orthogonal_(p["aW3"], 0.01, generator=gen)
            nn.init.orthogonal_(w, math.sqrt(2), generator=gen); p["W1"][H:] = w
            nn.init.orthogonal_(p["cW2"], math.sqrt(2), generator=gen)
            nn.init.orthogonal_(p["cW3"], 1.0, generator=gen)
            for b in ("b1", "ab2", "ab3", "cb2", "cb3"):
                p[b].zero_()
            p["log_std"].fill_(init_log_std)

    # ---- inference ------------------------------------------------------------------------
    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean (B, A), value (B,)) for normalised observations x (B, O)."""
        p, H = self.p, self.hidden
        h1 = torch.tanh(torch.addmm(p["b1"], x, p["W1"].t()))
        h2a = torch.tanh(torch.addmm(p["ab2"], h1[:, :H], p["aW2"].t()))
        h2c = torch.tanh(torch.addmm(p["cb2"], h1[:, H:], p["cW2"].t()))
        mu = torch.addmm(p["ab3"], h2a, p["aW3"].t())
        v = torch.addmm(p["cb3"], h2c, p["cW3"].t())
        return mu, v[:, 0]

    def mean_action(self, x: torch.Tensor) -> torch.Tensor:
        p, H = self.p, self.hidden
        h1 = torch.tanh(torch.addmm(p["b1"][:H], x, p["W1"][:H].t()))
        h2 = torch.tanh(torch.addmm(p["ab2"], h1, p["aW2"].t()))
        return torch.addmm(p["ab3"], h2, p["aW3"].t())

    def value(self, x: torch.Tensor) -> torch.Tensor:
        p, H = self.p, self.hidden
        h1 = torch.tanh(torch.addmm(p["b1"][H:], x, p["W1"][H:].t()))
        h2 = torch.tanh(torch.addmm(p["cb2"], h1, p["cW2"].t()))
        return torch.addmm(p["cb3"], h2, p["cW3"].t())[:, 0]

    def act(self, x: torch.Tensor, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Samples a ~ N(mu, std): (action, log-prob, value)."""
        return self.sample(*self.forward(x), gen)

    def sample(self, mu: torch.Tensor, v: torch.Tensor, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """`act` given the forward pass (mu, v) from any kernel."""
        ls = self.p["log_std"]
        eps = torch.randn(mu.shape, generator=gen)
        a = mu + eps * ls.exp()
        lp = -0.5 * (eps * eps).sum(1) - ls.sum() - 0.5 * self.act_dim * LOG_2PI
        return a, lp, v

    def entropy(self) -> float:
        return float((0.5 + 0.5 * LOG_2PI + self.p["log_std"]).sum())

    # ---- update -----------------------------------------------------------------------------
    @staticmethod
    def normalize_minibatch_adv(adv_mb: torch.Tensor) -> torch.Tensor:
        """(n_minibatches, B): each row normalised as CleanRL normalises one mini-batch."""
        return (adv_mb - adv_mb.mean(1, keepdim=True)) / (adv_mb.std(1, keepdim=True) + 1e-8)

    def loss_autograd(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss, norm_adv):
        """The PPO loss through autograd on the nn.Sequential modules, backward run: (loss,
        actor, critic, log_std) with the gradients on the modules' parameters."""
        loss, _, _, _, _, actor, critic, log_std = self._autograd(x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef,
                                                                  vf_coef, clip_vloss, norm_adv)
        return loss, actor, critic, log_std

    def _autograd(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss, norm_adv):
        actor, critic = self.actor_module(), self.critic_module()
        log_std = nn.Parameter(self.p["log_std"].clone())
        mu = actor(x)
        v = critic(x)[:, 0]
        dist = torch.distributions.Normal(mu, log_std.exp())
        lp = dist.log_prob(act).sum(1)
        logratio = lp - old_lp
        ratio = logratio.exp()
        if norm_adv:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1 - clip_coef, 1 + clip_coef)).mean()
        if clip_vloss:
            vu = (v - ret) ** 2
            vc = old_v + torch.clamp(v - old_v, -clip_coef, clip_coef)
            v_loss = 0.5 * torch.max(vu, (vc - ret) ** 2).mean()
        else:
            v_loss = 0.5 * ((v - ret) ** 2).mean()
        ent = dist.entropy().sum(1).mean()
        loss = pg - ent_coef * ent + vf_coef * v_loss
        loss.backward()
        return loss, pg.detach(), v_loss.detach(), ratio.detach(), logratio.detach(), actor, critic, log_std

    def grad_autograd(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss, norm_adv):
        """d loss / d theta through autograd, written into self.grad in the flat layout;
        returns (pg_loss, v_loss, ratio, logratio) as tensors (the C kernel's grad_stats)."""
        _, pg, v_loss, ratio, logratio, actor, critic, log_std = self._autograd(
            x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss, norm_adv)
        H, g = self.hidden, self.g
        with torch.no_grad():
            g["W1"][:H], g["b1"][:H] = actor[0].weight.grad, actor[0].bias.grad
            g["aW2"][:], g["ab2"][:] = actor[2].weight.grad, actor[2].bias.grad
            g["aW3"][:], g["ab3"][:] = actor[4].weight.grad, actor[4].bias.grad
            g["W1"][H:], g["b1"][H:] = critic[0].weight.grad, critic[0].bias.grad
            g["cW2"][:], g["cb2"][:] = critic[2].weight.grad, critic[2].bias.grad
            g["cW3"][:], g["cb3"][:] = critic[4].weight.grad, critic[4].bias.grad
            g["log_std"][:] = log_std.grad
        return pg, v_loss, ratio, logratio

    # ---- modules / state ---------------------------------------------------------------
    def actor_module(self) -> nn.Sequential:
        H = self.hidden
        m = nn.Sequential(nn.Linear(self.obs_dim, H), nn.Tanh(), nn.Linear(H, H), nn.Tanh(), nn.Linear(H, self.act_dim))
        with torch.no_grad():
            m[0].weight.copy_(self.p["W1"][:H]); m[0].bias.copy_(self.p["b1"][:H])
            m[2].weight.copy_(self.p["aW2"]); m[2].bias.copy_(self.p["ab2"])
            m[4].weight.copy_(self.p["aW3"]); m[4].bias.copy_(self.p["ab3"])
        return m

    def critic_module(self) -> nn.Sequential:
        H = self.hidden
        m = nn.Sequential(nn.Linear(self.obs_dim, H), nn.Tanh(), nn.Linear(H, H), nn.Tanh(), nn.Linear(H, 1))
        with torch.no_grad():
            m[0].weight.copy_(self.p["W1"][H:]); m[0].bias.copy_(self.p["b1"][H:])
            m[2].weight.copy_(self.p["cW2"]); m[2].bias.copy_(self.p["cb2"])
            m[4].weight.copy_(self.p["cW3"]); m[4].bias.copy_(self.p["cb3"])
        return m

    def load_modules(self, actor: dict, critic: dict, log_std) -> None:
        H = self.hidden
        with torch.no_grad():
            self.p["W1"][:H] = actor["0.weight"]; self.p["b1"][:H] = actor["0.bias"]
            self.p["aW2"][:] = actor["2.weight"]; self.p["ab2"][:] = actor["2.bias"]
            self.p["aW3"][:] = actor["4.weight"]; self.p["ab3"][:] = actor["4.bias"]
            self.p["W1"][H:] = critic["0.weight"]; self.p["b1"][H:] = critic["0.bias"]
            self.p["cW2"][:] = critic["2.weight"]; self.p["cb2"][:] = critic["2.bias"]
            self.p["cW3"][:] = critic["4.weight"]; self.p["cb3"][:] = critic["4.bias"]
            self.p["log_std"][:] = torch.as_tensor(log_std, dtype=torch.float32)


class Adam:
    """torch.optim.Adam's update (eps outside the sqrt, bias-corrected) on one flat tensor: the
    moments the C kernel updates in place, and `step` for the autograd path."""

    def __init__(self, theta: torch.Tensor, lr: float, betas=(0.9, 0.999), eps: float = 1e-5):
        self.theta, self.lr, self.b1, self.b2, self.eps = theta, lr, betas[0], betas[1], eps
        self.m = torch.zeros_like(theta)
        self.v = torch.zeros_like(theta)
        self.t = 0

    def step(self, grad: torch.Tensor) -> None:
        self.t += 1
        self.m.lerp_(grad, 1 - self.b1)
        self.v.mul_(self.b2).addcmul_(grad, grad, value=1 - self.b2)
        bc1 = 1 - self.b1 ** self.t
        bc2 = 1 - self.b2 ** self.t
        denom = (self.v.sqrt() / math.sqrt(bc2)).add_(self.eps)
        self.theta.addcdiv_(self.m, denom, value=-self.lr / bc1)

    def state_dict(self) -> dict:
        return {"m": self.m.clone(), "v": self.v.clone(), "t": self.t, "lr": self.lr}


def clip_grad_norm_(grad: torch.Tensor, max_norm: float) -> torch.Tensor:
    """As torch.nn.utils.clip_grad_norm_ over all parameters (one flat gradient)."""
    norm = torch.linalg.vector_norm(grad)
    grad.mul_(torch.clamp(max_norm / (norm + 1e-6), max=1.0))
    return norm
