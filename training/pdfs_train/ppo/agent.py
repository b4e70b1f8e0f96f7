"""Gaussian PPO actor-critic with a fast, autograd-free update kernel.

Networks (contracts.md 6): actor `Linear(12,64) Tanh Linear(64,64) Tanh Linear(64,3)` giving
the action mean; a state-independent `log_std` (3); critic of the same shape with one output.
Initialisation as CleanRL: orthogonal, gain sqrt(2) for hidden layers, 0.01 for the actor
output, 1 for the critic output, zero biases.

All parameters live in one flat tensor `theta` (views give each weight), so that the Adam step
and the global gradient-norm clipping are a handful of tensor ops. `loss_and_grad` computes the
CleanRL PPO loss (clipped surrogate, optionally clipped value loss, entropy bonus) and its exact
gradient by hand: on a 2-core CPU autograd costs about 0.6 ms per mini-batch of 64, which caps
PPO at a few thousand steps per second; the hand-written backward is about 5x cheaper.
`loss_autograd` is the same loss through autograd: `tests/training/test_ppo_grad.py` checks that
both give the same gradient. `actor_module()` / `critic_module()` return ordinary
`nn.Sequential`s with the same weights (checkpoints, export).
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
        self._pt = {k: v.t() for k, v in self.p.items() if v.dim() == 2}   # live transposed views
        self._zero = torch.zeros(())
        self._lp_const = 0.5 * act_dim * LOG_2PI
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
    def loss_and_grad(self, x, act, old_lp, adv, ret, old_v, clip_coef: float, ent_coef: float,
                      vf_coef: float, clip_vloss: bool, norm_adv: bool, stats: bool = True):
        """Writes d loss / d theta into self.grad. With stats: returns (pg_loss, v_loss,
        ratio, logratio) as tensors; without, returns (None, None, ratio, logratio).

        `adv` is normalised here when norm_adv (CleanRL: per mini-batch); `Agent.
        normalize_minibatch_adv` does the same for many mini-batches at once, after which
        the caller passes norm_adv=False."""
        p, g, pt, H = self.p, self.g, self._pt, self.hidden
        B = x.shape[0]
        h1 = torch.tanh(torch.addmm(p["b1"], x, pt["W1"]))
        h1a, h1c = h1[:, :H], h1[:, H:]
        h2a = torch.tanh(torch.addmm(p["ab2"], h1a, pt["aW2"]))
        h2c = torch.tanh(torch.addmm(p["cb2"], h1c, pt["cW2"]))
        mu = torch.addmm(p["ab3"], h2a, pt["aW3"])
        v = torch.addmm(p["cb3"], h2c, pt["cW3"]).view(B)
        ls = p["log_std"]
        inv_std = torch.exp(-ls)
        u = (act - mu).mul_(inv_std)
        uu = u * u
        logratio = uu.sum(1).mul_(-0.5).sub_(ls.sum().add_(self._lp_const)).sub_(old_lp)
        ratio = logratio.exp()
        if norm_adv:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg1 = adv * ratio                      # = -(unclipped objective term)
        pg2 = adv * ratio.clamp(1 - clip_coef, 1 + clip_coef)
        sel = pg1 <= pg2                        # max(-pg1, -pg2) is the unclipped term
        # d loss / d lp = d pg / d ratio * ratio = -adv * ratio / B where the unclipped term wins
        g_lp = torch.where(sel, pg1, self._zero).mul_(-1.0 / B)
        g_mu = (u * inv_std).mul_(g_lp[:, None])
        torch.sum((uu - 1.0).mul_(g_lp[:, None]), 0, out=g["log_std"])
        g["log_std"].sub_(ent_coef)
        if clip_vloss:
            dv = v - old_v
            e1 = v - ret
            e2 = (old_v - ret).add_(dv.clamp(-clip_coef, clip_coef))
            l1, l2 = e1 * e1, e2 * e2
            inr = dv.abs() <= clip_coef
            g_v = torch.where(l1 >= l2, e1, torch.where(inr, e2, self._zero)).mul_(vf_coef / B)
        else:
            e1 = v - ret
            g_v = e1 * (vf_coef / B)
        g_v = g_v.view(B, 1)
        # actor backward
        torch.mm(g_mu.t(), h2a, out=g["aW3"])
        torch.sum(g_mu, 0, out=g["ab3"])
        g_z2a = torch.mm(g_mu, p["aW3"]).mul_(1 - h2a * h2a)
        torch.mm(g_z2a.t(), h1a, out=g["aW2"])
        torch.sum(g_z2a, 0, out=g["ab2"])
        # critic backward
        torch.mm(g_v.t(), h2c, out=g["cW3"])
        torch.sum(g_v, 0, out=g["cb3"])
        g_z2c = torch.mm(g_v, p["cW3"]).mul_(1 - h2c * h2c)
        torch.mm(g_z2c.t(), h1c, out=g["cW2"])
        torch.sum(g_z2c, 0, out=g["cb2"])
        g_z1 = torch.cat([torch.mm(g_z2a, p["aW2"]), torch.mm(g_z2c, p["cW2"])], 1).mul_(1 - h1 * h1)
        torch.mm(g_z1.t(), x, out=g["W1"])
        torch.sum(g_z1, 0, out=g["b1"])
        if not stats:
            return None, None, ratio, logratio
        pg_loss = -torch.minimum(pg1, pg2).mean()
        v_loss = 0.5 * (torch.maximum(l1, l2) if clip_vloss else e1 * e1).mean()
        return pg_loss, v_loss, ratio, logratio

    @staticmethod
    def normalize_minibatch_adv(adv_mb: torch.Tensor) -> torch.Tensor:
        """(n_minibatches, B): each row normalised as CleanRL normalises one mini-batch."""
        return (adv_mb - adv_mb.mean(1, keepdim=True)) / (adv_mb.std(1, keepdim=True) + 1e-8)

    def loss_autograd(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss, norm_adv):
        """Reference: the same loss through autograd on the nn.Sequential modules (tests only)."""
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
        return loss, actor, critic, log_std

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
    """torch.optim.Adam's update (eps outside the sqrt, bias-corrected) on one flat tensor."""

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
