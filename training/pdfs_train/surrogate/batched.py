"""Several residual MLPs fitted as one stacked model (the surrogate's experts and baselines).

`fit_stacked(tasks, cfg)` trains K networks of the same width and depth at once: every weight
is stacked over a leading expert axis and each layer is one `torch.baddbmm` over it. Each
network still sees only its own rows (its mode's, or all of them for a global baseline), its
own mini-batches (its own permutation per epoch), its own z-scores, Adam state, learning-rate
schedule and early stopping; a network that stops is dropped from the stack with its best
weights kept, so the others carry on at the smaller width. With dropout 0 and the same
generators it computes what `train.fit_expert` computes one network at a time, to float
rounding (tests/training/test_surrogate_batched.py); with dropout the masks are drawn for the
whole stack at once, so the streams differ from the one-at-a-time loop's.

Networks whose epochs hold different numbers of mini-batches run in lock step: at each step
every network in the stack takes its next mini-batch, and a network whose epoch ends runs its
validation and starts its next epoch while the others go on. The last mini-batch of an epoch
may be shorter than the others' in the same step; its rows are padded and weighted out of the
loss (every layer acts on rows independently, so padding changes nothing else).

Adam is written out over the stacked tensors (the formula of `torch.optim.Adam` with L2
weight decay, per-network step counts and learning rates), so that a network's update does
not depend on the others in the stack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from pdfs_train.surrogate.model import ResidualMLP

SCHEDULES = ("constant", "cosine")


@dataclass
class StackTask:
    """One network to fit: normalised training and validation rows and its generator (init
    seed first, then one permutation per epoch, as `fit_expert` draws them)."""

    name: str
    x: torch.Tensor
    y: torch.Tensor
    xv: torch.Tensor
    yv: torch.Tensor
    gen: torch.Generator
    residual: bool = True


@dataclass
class StackFit:
    net: ResidualMLP
    epochs: int
    best_epoch: int
    best_val_loss: float
    history: list[tuple[float, float]] = field(default_factory=list)


def init_net(task: StackTask, cfg) -> ResidualMLP:
    """The network's initial weights, drawn as `fit_expert` draws them."""
    init = torch.Generator().manual_seed(int(torch.randint(0, 2**62, (1,), generator=task.gen)))
    with torch.random.fork_rng():
        torch.manual_seed(int(torch.randint(0, 2**62, (1,), generator=init)))
        return ResidualMLP(task.x.shape[1], task.y.shape[1], cfg.hidden, cfg.depth, cfg.dropout, cfg.ln_eps,
                           task.residual)


class _Stack:
    """The stacked parameters of the networks still training, with their Adam state."""

    def __init__(self, nets: list[ResidualMLP]):
        st = lambda f: torch.stack([f(n).detach() for n in nets]).contiguous()  # noqa: E731
        self.depth = len(nets[0].blocks)
        self.eps = nets[0].blocks[0].ln.eps
        p = {"w_in": st(lambda n: n.inp.weight.t()), "b_in": st(lambda n: n.inp.bias[None]),
             "w_out": st(lambda n: n.out.weight.t()), "b_out": st(lambda n: n.out.bias[None])}
        for i in range(self.depth):
            p[f"w{i}"] = st(lambda n, i=i: n.blocks[i].lin.weight.t())
            p[f"b{i}"] = st(lambda n, i=i: n.blocks[i].lin.bias[None])
            p[f"g{i}"] = st(lambda n, i=i: n.blocks[i].ln.weight[None])
            p[f"be{i}"] = st(lambda n, i=i: n.blocks[i].ln.bias[None])
        self.p = {k: v.requires_grad_(True) for k, v in p.items()}
        self.m = {k: torch.zeros_like(v) for k, v in p.items()}
        self.v = {k: torch.zeros_like(v) for k, v in p.items()}
        self.res = torch.tensor([1.0 if n.blocks[0].residual else 0.0 for n in nets]).view(-1, 1, 1)
        self.H = self.p["w_in"].shape[2]

    def forward(self, x: torch.Tensor, dropout: float, training: bool, j: int | None = None) -> torch.Tensor:
        """x (K, B, d_in) through every network of the stack, or (1, B, d_in) through the
        network at position j alone."""
        sel = slice(None) if j is None else slice(j, j + 1)
        p = {k: v[sel] for k, v in self.p.items()}
        res = self.res[sel]
        h = torch.baddbmm(p["b_in"], x, p["w_in"])
        for i in range(self.depth):
            y = torch.baddbmm(p[f"b{i}"], h, p[f"w{i}"])
            y = torch.layer_norm(y, (self.H,), None, None, self.eps)
            y = torch.nn.functional.silu(torch.addcmul(p[f"be{i}"], y, p[f"g{i}"]))
            if dropout > 0 and training:
                y = torch.nn.functional.dropout(y, dropout, True)
            h = y + h * res
        return torch.baddbmm(p["b_out"], h, p["w_out"])

    @torch.no_grad()
    def adam(self, lr: torch.Tensor, step: torch.Tensor, wd: float, b1=0.9, b2=0.999, eps=1e-8) -> None:
        """One Adam step per network: lr and step are (K,) tensors."""
        bc1 = 1 - b1 ** step
        bc2_sqrt = (1 - b2 ** step).sqrt()
        step_size = (lr / bc1).view(-1, 1, 1)
        bc2_sqrt = bc2_sqrt.view(-1, 1, 1)
        for k, p in self.p.items():
            g = p.grad
            if wd:
                g = g.add(p, alpha=wd)
            self.m[k].lerp_(g, 1 - b1)
            self.v[k].mul_(b2).addcmul_(g, g, value=1 - b2)
            denom = (self.v[k].sqrt() / bc2_sqrt).add_(eps)
            p.sub_(step_size * self.m[k] / denom)
            p.grad = None

    def keep(self, rows: list[int]) -> None:
        """Drops every network not in `rows` (positions in the current stack)."""
        idx = torch.tensor(rows, dtype=torch.long)
        self.p = {k: v.detach()[idx].contiguous().requires_grad_(True) for k, v in self.p.items()}
        self.m = {k: v[idx].contiguous() for k, v in self.m.items()}
        self.v = {k: v[idx].contiguous() for k, v in self.v.items()}
        self.res = self.res[idx]

    def snapshot(self, j: int) -> dict[str, torch.Tensor]:
        return {k: v.detach()[j].clone() for k, v in self.p.items()}


def _to_net(snap: dict[str, torch.Tensor], task: StackTask, cfg) -> ResidualMLP:
    net = ResidualMLP(task.x.shape[1], task.y.shape[1], cfg.hidden, cfg.depth, cfg.dropout, cfg.ln_eps,
                      task.residual)
    with torch.no_grad():
        net.inp.weight.copy_(snap["w_in"].t())
        net.inp.bias.copy_(snap["b_in"][0])
        net.out.weight.copy_(snap["w_out"].t())
        net.out.bias.copy_(snap["b_out"][0])
        for i, b in enumerate(net.blocks):
            b.lin.weight.copy_(snap[f"w{i}"].t())
            b.lin.bias.copy_(snap[f"b{i}"][0])
            b.ln.weight.copy_(snap[f"g{i}"][0])
            b.ln.bias.copy_(snap[f"be{i}"][0])
    return net.eval()


def _mixed(pred: torch.Tensor, target: torch.Tensor, w: torch.Tensor, w_mse: float, w_mae: float) -> torch.Tensor:
    """Per network: the mixed loss averaged over its valid rows (w: (K, B) row weights, each
    row 1 / n_valid or 0)."""
    e = pred - target
    per_row = w_mse * e.pow(2).sum(-1) + w_mae * e.abs().sum(-1)
    return (per_row * w).sum(-1)


def lr_factor(schedule: str, t: int, total: int) -> float:
    """Learning-rate multiplier after t of `total` steps."""
    if schedule == "constant":
        return 1.0
    if schedule == "cosine":
        return 0.5 * (1.0 + math.cos(math.pi * min(t, total) / max(total, 1)))
    raise ValueError(f"surrogate.lr_schedule must be one of {SCHEDULES}, got {schedule!r}")


def fit_stacked(tasks: list[StackTask], cfg, log=None, max_steps: int | None = None) -> list[StackFit]:
    """Fits every task's network (see the module docstring). `cfg` is a SurrogateConfig;
    `max_steps` (benchmarks, tests) stops after that many lock steps."""
    for t in tasks:
        if len(t.x) == 0:
            raise ValueError(f"no training transitions for model '{t.name}'; record more episodes (dataset.n_episodes)")
    nets = [init_net(t, cfg) for t in tasks]
    stack = _Stack(nets)
    K, bs = len(tasks), cfg.batch_size
    n = [len(t.x) for t in tasks]
    steps_per_epoch = [math.ceil(nk / bs) for nk in n]
    total = [cfg.max_epochs * s for s in steps_per_epoch]
    active = list(range(K))                 # task index of each stack position
    perm = [torch.randperm(n[k], generator=tasks[k].gen) for k in range(K)]
    pos = [0] * K
    epoch = [1] * K
    t_step = [0] * K
    run_loss = [0.0] * K
    run_cnt = [0] * K
    best = [float("inf")] * K
    best_epoch = [0] * K
    since = [0] * K
    best_snap: list[dict | None] = [None] * K
    hist: list[list[tuple[float, float]]] = [[] for _ in range(K)]
    done_epochs = [0] * K
    steps = 0
    while active and (max_steps is None or steps < max_steps):
        steps += 1
        ka = len(active)
        sizes = [min(bs, n[k] - pos[k]) for k in active]
        B = max(sizes)
        idx = torch.zeros(ka, B, dtype=torch.long)
        w = torch.zeros(ka, B)
        for j, k in enumerate(active):
            idx[j, :sizes[j]] = perm[k][pos[k]:pos[k] + sizes[j]]
            w[j, :sizes[j]] = 1.0 / sizes[j]
        xb = torch.stack([tasks[k].x[idx[j]] for j, k in enumerate(active)])
        yb = torch.stack([tasks[k].y[idx[j]] for j, k in enumerate(active)])
        losses = _mixed(stack.forward(xb, cfg.dropout, True), yb, w, cfg.loss_mse_weight, cfg.loss_mae_weight)
        losses.sum().backward()
        for j, k in enumerate(active):
            t_step[k] += 1
        lr = torch.tensor([cfg.lr * lr_factor(cfg.lr_schedule, t_step[k] - 1, total[k]) for k in active])
        stack.adam(lr, torch.tensor([float(t_step[k]) for k in active]), cfg.weight_decay)
        lv = losses.detach()
        ended = []
        for j, k in enumerate(active):
            run_loss[k] += float(lv[j]) * sizes[j]
            run_cnt[k] += sizes[j]
            pos[k] += sizes[j]
            if pos[k] >= n[k]:
                ended.append(j)
        stop = []
        for j in ended:
            k = active[j]
            with torch.no_grad():
                e = stack.forward(tasks[k].xv[None], cfg.dropout, False, j=j)[0] - tasks[k].yv
                vl = float(cfg.loss_mse_weight * e.pow(2).sum(-1).mean() + cfg.loss_mae_weight * e.abs().sum(-1).mean())
            hist[k].append((run_loss[k] / run_cnt[k], vl))
            done_epochs[k] = epoch[k]
            if vl < best[k] - 1e-9:
                best[k], best_epoch[k], since[k] = vl, epoch[k], 0
                best_snap[k] = stack.snapshot(j)
            else:
                since[k] += 1
            if since[k] >= cfg.patience or epoch[k] >= cfg.max_epochs:
                stop.append(j)
                if log is not None:
                    log(f"surrogate {tasks[k].name}: {epoch[k]} epochs (best {best_epoch[k]}), val loss {best[k]:.4f}")
                continue
            epoch[k] += 1
            pos[k], run_loss[k], run_cnt[k] = 0, 0.0, 0
            perm[k] = torch.randperm(n[k], generator=tasks[k].gen)
        if stop:
            keep = [j for j in range(ka) if j not in stop]
            if keep:
                stack.keep(keep)
            active = [active[j] for j in keep]
    for j, k in enumerate(active):            # stopped by max_steps: the best so far, or the current weights
        if best_snap[k] is None:
            best_snap[k] = stack.snapshot(j)
    return [StackFit(_to_net(best_snap[k], tasks[k], cfg), done_epochs[k], best_epoch[k], best[k], hist[k])
            for k in range(K)]
