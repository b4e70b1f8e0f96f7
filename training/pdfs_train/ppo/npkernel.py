"""The PPO mini-batch step in NumPy on the agent's flat parameter buffer (zero-copy views of
the torch tensors): loss gradient, global-norm clipping and Adam, the same arithmetic as
`Agent.loss_and_grad` + `clip_grad_norm_` + `Adam.step`, at about half the per-call overhead
of torch eager on a small CPU (NumPy ops cost ~1 us, torch's ~3-5 us; a mini-batch of 64 is
all overhead). `tests/training/test_ppo_grad.py` checks it against autograd and the torch path.
"""

from __future__ import annotations

import math

import numpy as np

from pdfs_train.ppo.agent import Adam, Agent


class NumpyStep:
    def __init__(self, agent: Agent, opt: Adam):
        self.agent, self.opt = agent, opt
        self.p = {k: v.numpy() for k, v in agent.p.items()}
        self.g = {k: v.numpy() for k, v in agent.g.items()}
        self.theta = agent.theta.numpy()
        self.grad = agent.grad.numpy()
        self.m = opt.m.numpy()
        self.v = opt.v.numpy()
        self.H = agent.hidden
        self.lp_const = np.float32(0.5 * agent.act_dim * math.log(2 * math.pi))
        self._tmp = np.empty_like(self.theta)

    def grad_only(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss):
        """Gradient into agent.grad for normalised-advantage inputs; returns (ratio, logratio)."""
        p, g, H = self.p, self.g, self.H
        B = x.shape[0]
        f32 = np.float32
        W1, aW2, aW3, cW2, cW3 = p["W1"], p["aW2"], p["aW3"], p["cW2"], p["cW3"]
        h1 = x @ W1.T
        h1 += p["b1"]
        np.tanh(h1, out=h1)
        h1a, h1c = h1[:, :H], h1[:, H:]
        h2a = h1a @ aW2.T
        h2a += p["ab2"]
        np.tanh(h2a, out=h2a)
        h2c = h1c @ cW2.T
        h2c += p["cb2"]
        np.tanh(h2c, out=h2c)
        mu = h2a @ aW3.T
        mu += p["ab3"]
        v = h2c @ cW3[0]
        v += p["cb3"][0]
        ls = p["log_std"]
        inv_std = np.exp(-ls)
        u = act - mu
        u *= inv_std
        uu = u * u
        logratio = uu.sum(1)
        logratio *= f32(-0.5)
        logratio -= ls.sum() + self.lp_const
        logratio -= old_lp
        ratio = np.exp(logratio)
        pg1 = adv * ratio
        pg2 = adv * np.clip(ratio, f32(1 - clip_coef), f32(1 + clip_coef))
        gl = np.where(pg1 <= pg2, pg1, f32(0))
        gl *= f32(-1.0 / B)
        gl = gl[:, None]
        g_mu = u * inv_std
        g_mu *= gl
        uu -= f32(1)
        uu *= gl
        np.sum(uu, 0, out=g["log_std"])
        g["log_std"] -= f32(ent_coef)
        e1 = v - ret
        if clip_vloss:
            dv = v - old_v
            e2 = (old_v - ret) + np.clip(dv, f32(-clip_coef), f32(clip_coef))
            g_v = np.where(e1 * e1 >= e2 * e2, e1, np.where(np.abs(dv) <= clip_coef, e2, f32(0)))
        else:
            g_v = e1
        g_v *= f32(vf_coef / B)
        np.matmul(g_mu.T, h2a, out=g["aW3"])
        np.sum(g_mu, 0, out=g["ab3"])
        g_z2a = g_mu @ aW3
        g_z2a *= f32(1) - h2a * h2a
        np.matmul(g_z2a.T, h1a, out=g["aW2"])
        np.sum(g_z2a, 0, out=g["ab2"])
        np.matmul(g_v, h2c, out=g["cW3"][0])
        g["cb3"][0] = g_v.sum()
        g_z2c = np.multiply.outer(g_v, cW3[0])
        g_z2c *= f32(1) - h2c * h2c
        np.matmul(g_z2c.T, h1c, out=g["cW2"])
        np.sum(g_z2c, 0, out=g["cb2"])
        g_z1 = np.empty_like(h1)
        np.matmul(g_z2a, aW2, out=g_z1[:, :H])
        np.matmul(g_z2c, cW2, out=g_z1[:, H:])
        h1 *= h1
        np.subtract(f32(1), h1, out=h1)
        g_z1 *= h1
        np.matmul(g_z1.T, x, out=g["W1"])
        np.sum(g_z1, 0, out=g["b1"])
        return ratio, logratio

    def step(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss, max_grad_norm):
        ratio, logratio = self.grad_only(x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss)
        gr = self.grad
        norm = float(np.sqrt(np.dot(gr, gr)))
        coef = max_grad_norm / (norm + 1e-6)
        if coef < 1.0:
            gr *= np.float32(coef)
        o = self.opt
        o.t += 1
        b1, b2 = o.b1, o.b2
        m, v, tmp = self.m, self.v, self._tmp
        # m = b1 m + (1 - b1) g ; v = b2 v + (1 - b2) g^2   (torch: lerp_, mul_().addcmul_())
        np.subtract(gr, m, out=tmp)
        tmp *= np.float32(1 - b1)
        m += tmp
        np.multiply(gr, gr, out=tmp)
        tmp *= np.float32(1 - b2)
        v *= np.float32(b2)
        v += tmp
        bc1 = 1 - b1 ** o.t
        bc2 = 1 - b2 ** o.t
        np.sqrt(v, out=tmp)
        tmp *= np.float32(1.0 / math.sqrt(bc2))
        tmp += np.float32(o.eps)
        np.divide(m, tmp, out=tmp)
        tmp *= np.float32(o.lr / bc1)
        self.theta -= tmp
        return ratio, logratio
