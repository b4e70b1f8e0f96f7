"""Training and evaluation of the partitioned surrogate and the global baselines.

Per appendix A: each expert sees only its mode's transitions of the training episodes, with
z-score statistics of its own inputs and outputs; loss 0.7 MSE + 0.3 MAE on the normalised
increments; Adam (lr `surrogate.lr`, weight decay 1e-5, constant or cosine-annealed over
`max_epochs`: `surrogate.lr_schedule`), mini-batches of `surrogate.batch_size`, early stopping
after `patience` epochs without a lower validation loss (the best weights are kept).
The global baselines (`global_mlp`: no skip connections; `global_resmlp`) see every mode.

`train_all` fits all of them as one stacked model (`surrogate.batched`); `fit_expert` is the
one-network loop, kept as the oracle the stacked fit is tested against and as the benchmark's
baseline (bench/surrogate_fit_speed.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from pdfs_train.config import SurrogateConfig
from pdfs_train.dataset import Dataset
from pdfs_train.seeding import torch_gen
from pdfs_train.surrogate.metrics import mae_scaled, r2_per_dim, r2_score
from pdfs_train.surrogate.batched import StackTask, fit_stacked, lr_factor
from pdfs_train.surrogate.model import ResidualMLP, mixed_loss
from pdfs_train.surrogate.modes import MODE_NAMES
from pdfs_train.surrogate.partitioned import Expert, Surrogate, ZScore, integrate_pose

MODEL_KINDS = ("partitioned", "global_mlp", "global_resmlp")


@dataclass
class FitResult:
    expert: Expert
    epochs: int
    best_epoch: int
    best_val_loss: float
    history: list[tuple[float, float]]
    seconds: float


def fit_expert(x_tr: np.ndarray, y_tr: np.ndarray, x_va: np.ndarray, y_va: np.ndarray,
               cfg: SurrogateConfig, gen: torch.Generator, residual: bool = True) -> FitResult:
    if len(x_tr) == 0:
        raise ValueError("no training transitions for this model; record more episodes (dataset.n_episodes)")
    t0 = time.perf_counter()
    xn, yn = ZScore.fit(x_tr), ZScore.fit(y_tr)
    xt = xn.fwd(torch.as_tensor(x_tr, dtype=torch.float32))
    yt = yn.fwd(torch.as_tensor(y_tr, dtype=torch.float32))
    have_val = len(x_va) > 0
    xv = xn.fwd(torch.as_tensor(x_va, dtype=torch.float32)) if have_val else xt
    yv = yn.fwd(torch.as_tensor(y_va, dtype=torch.float32)) if have_val else yt
    init = torch.Generator().manual_seed(int(torch.randint(0, 2**62, (1,), generator=gen)))
    with torch.random.fork_rng():
        torch.manual_seed(int(torch.randint(0, 2**62, (1,), generator=init)))
        net = ResidualMLP(x_tr.shape[1], y_tr.shape[1], cfg.hidden, cfg.depth, cfg.dropout, cfg.ln_eps, residual)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    best, best_state, best_epoch, since = float("inf"), None, 0, 0
    history: list[tuple[float, float]] = []
    n = len(xt)
    total = cfg.max_epochs * ((n + cfg.batch_size - 1) // cfg.batch_size)
    t_step = 0
    epoch = 0
    for epoch in range(1, cfg.max_epochs + 1):
        net.train()
        perm = torch.randperm(n, generator=gen)
        tot, cnt = 0.0, 0
        for i in range(0, n, cfg.batch_size):
            idx = perm[i:i + cfg.batch_size]
            # dropout masks come from the global generator, seeded from `gen` each epoch
            loss = mixed_loss(net(xt[idx]), yt[idx], cfg.loss_mse_weight, cfg.loss_mae_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            for group in opt.param_groups:
                group["lr"] = cfg.lr * lr_factor(cfg.lr_schedule, t_step, total)
            t_step += 1
            opt.step()
            tot += float(loss.detach()) * len(idx)
            cnt += len(idx)
        net.eval()
        with torch.no_grad():
            vl = float(mixed_loss(net(xv), yv, cfg.loss_mse_weight, cfg.loss_mae_weight))
        history.append((tot / cnt, vl))
        if vl < best - 1e-9:
            best, best_epoch, since = vl, epoch, 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        else:
            since += 1
            if since >= cfg.patience:
                break
    assert best_state is not None
    net.load_state_dict(best_state)
    net.eval()
    return FitResult(Expert(net, xn, yn), epoch, best_epoch, best, history, time.perf_counter() - t0)


def _groups(kind: str):
    return [(m, name) for m, name in enumerate(MODE_NAMES)] if kind == "partitioned" else [(None, "all")]


def train_all(ds: Dataset, cfg: SurrogateConfig, seed: int, kinds=MODEL_KINDS, log=print,
              stacked: bool = True) -> tuple[dict[str, Surrogate], dict]:
    """Trains the partitioned surrogate (and the global baselines). Returns models + fit info.

    stacked (the pipeline's way): every network of every kind in one stacked model
    (`surrogate.batched.fit_stacked`), each with its own generator
    `torch_gen(seed, "surrogate-KIND-MODE")`. stacked=False: the networks one after another
    (`fit_expert`, the oracle and the benchmark's baseline), each kind's networks drawing from
    one generator `torch_gen(seed, "surrogate-KIND")` in turn."""
    tr = ds.transitions("train", cfg.mode_tol)
    va = ds.transitions("val", cfg.mode_tol)
    lo, hi = ds.state_bounds()
    # Global dropout masks: one deterministic torch stream for the networks fitted together
    # (the pipeline fits the partitioned experts and the global baselines apart)
    torch.manual_seed(int(torch.randint(0, 2**62, (1,), generator=torch_gen(seed, "surrogate-dropout-" + "+".join(kinds)))))
    parts = [(kind, m, name) for kind in kinds for m, name in _groups(kind)]
    rows = {}
    for kind, m, name in parts:
        sel_tr = slice(None) if m is None else tr.mode == m
        sel_va = slice(None) if m is None else va.mode == m
        rows[kind, name] = (tr.x[sel_tr], tr.y[sel_tr], va.x[sel_va], va.y[sel_va])
    fitted: dict[tuple[str, str], tuple[Expert, dict]] = {}
    if stacked:
        tasks, norms = [], []
        for kind, m, name in parts:
            x, y, xv, yv = rows[kind, name]
            if len(x) == 0:
                raise ValueError(f"no training transitions for {kind}/{name}; record more episodes (dataset.n_episodes)")
            xn, yn = ZScore.fit(x), ZScore.fit(y)
            xt = xn.fwd(torch.as_tensor(x, dtype=torch.float32))
            yt = yn.fwd(torch.as_tensor(y, dtype=torch.float32))
            have_val = len(xv) > 0
            tasks.append(StackTask(f"{kind}/{name}", xt, yt,
                                   xn.fwd(torch.as_tensor(xv, dtype=torch.float32)) if have_val else xt,
                                   yn.fwd(torch.as_tensor(yv, dtype=torch.float32)) if have_val else yt,
                                   torch_gen(seed, f"surrogate-{kind}-{name}"), residual=(kind != "global_mlp")))
            norms.append((xn, yn))
        t0 = time.perf_counter()
        fits = fit_stacked(tasks, cfg, log=log)
        secs = time.perf_counter() - t0
        for (kind, m, name), fr, (xn, yn) in zip(parts, fits, norms):
            fitted[kind, name] = (Expert(fr.net, xn, yn),
                                  {"epochs": fr.epochs, "best_epoch": fr.best_epoch, "best_val_loss": fr.best_val_loss,
                                   "history": fr.history})
        log(f"surrogate: {len(tasks)} networks stacked, {secs:.1f} s")
    else:
        gens = {kind: torch_gen(seed, f"surrogate-{kind}") for kind in kinds}
        for kind, m, name in parts:
            fr = fit_expert(*rows[kind, name], cfg, gens[kind], residual=(kind != "global_mlp"))
            fitted[kind, name] = (fr.expert, {"epochs": fr.epochs, "best_epoch": fr.best_epoch,
                                              "best_val_loss": fr.best_val_loss, "history": fr.history,
                                              "seconds": round(fr.seconds, 2)})
            log(f"surrogate {kind}/{name}: {fr.epochs} epochs (best {fr.best_epoch}), val loss {fr.best_val_loss:.4f}, {fr.seconds:.1f} s")
    models: dict[str, Surrogate] = {}
    info: dict[str, dict] = {}
    for kind in kinds:
        experts, fits_k = [], {}
        for m, name in _groups(kind):
            e, f = fitted[kind, name]
            experts.append(e)
            fits_k[name] = dict(f, n_train=int(len(rows[kind, name][0])), n_val=int(len(rows[kind, name][2])))
        models[kind] = Surrogate(experts, kind, ds.n_state, cfg.mode_tol,
                                 meta={"state_fields": list(ds.state_fields), "output_fields": list(ds.output_fields)},
                                 state_lo=torch.as_tensor(lo), state_hi=torch.as_tensor(hi)).eval()
        info[kind] = fits_k
    return models, info


BASELINE_KINDS = ("global_mlp", "global_resmlp")


def fit_baselines(ds: Dataset, cfg: SurrogateConfig, seed: int, meta: dict) -> dict:
    """The global baselines (ablation) fitted together and evaluated: a pure function of its
    arguments, run by the pipeline as a task beside the stages after the surrogate (a Ray
    worker with `--workers 2`). Returns per kind the checkpoint's state (`meta` added to its
    meta), the fit info and `report`'s figures, and the seconds it took."""
    t0 = time.perf_counter()
    torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    models, fits = train_all(ds, cfg, seed, kinds=BASELINE_KINDS, log=lambda *_: None)
    for m in models.values():
        m.meta.update(meta)
    return {"state": {k: m.state_dict() for k, m in models.items()}, "fits": fits,
            "acc": report(models, ds, cfg), "seconds": round(time.perf_counter() - t0, 2)}


def accuracy(model: Surrogate, ds: Dataset, split: str, mode_tol: float) -> dict:
    tr = ds.transitions(split, mode_tol)
    pred = model.predict(torch.as_tensor(tr.x), torch.as_tensor(tr.mode)).numpy()
    out = {}
    for m, name in enumerate(MODE_NAMES):
        sel = tr.mode == m
        if sel.sum() < 2:
            out[name] = {"n": int(sel.sum()), "r2": None, "mae": None}
            continue
        out[name] = {"n": int(sel.sum()), "r2": r2_score(tr.y[sel], pred[sel]),
                     "mae": mae_scaled(tr.y[sel], pred[sel]),
                     "r2_per_dim": dict(zip(ds.output_fields, r2_per_dim(tr.y[sel], pred[sel])))}
    out["all"] = {"n": int(len(tr.y)), "r2": r2_score(tr.y, pred), "mae": mae_scaled(tr.y, pred)}
    return out


@torch.no_grad()
def drift(model: Surrogate, ds: Dataset, split: str, ks, mode_tol: float) -> dict:
    """Drift(K) (appendix A): from every start k of every episode of `split` with k + K <= len,
    roll the model K cycles open-loop on the recorded actions. Reported: mean position error
    (m), mean heading error (deg) and mean state error in units of the state's std, overall and
    by the mode of the first step."""
    ep = ds.split_indices(split)
    S = torch.as_tensor(ds.state[ep], dtype=torch.float32)          # (E, K+1, ns)
    A = torch.as_tensor(ds.action[ep], dtype=torch.float32)         # (E, K, 3)
    P = torch.as_tensor(ds.pose[ep], dtype=torch.float32)           # (E, K+1, 3)
    E, K1, ns = S.shape
    Aprev = torch.cat([torch.zeros(E, 1, 3), A[:, :-1]], 1)
    sd = S.reshape(-1, ns).std(0)
    sd = torch.where(sd > 1e-9, sd, torch.ones_like(sd))
    res = {}
    for K in ks:
        starts = [(e, k) for e in range(E) for k in range(K1 - K)]
        if not starts:
            continue
        ei = torch.tensor([s[0] for s in starts])
        ki = torch.tensor([s[1] for s in starts])
        s_hat = S[ei, ki].clone()
        pose_hat = P[ei, ki].clone()
        first_mode = None
        for j in range(K):
            a, ap = A[ei, ki + j], Aprev[ei, ki + j]
            mode = model.modes(a, ap)
            if first_mode is None:
                first_mode = mode
            d = model.predict(torch.cat([s_hat, ap, a], 1), mode)
            s_hat = s_hat + d[:, :ns]
            if model.state_lo is not None:
                s_hat = torch.maximum(torch.minimum(s_hat, model.state_hi), model.state_lo)
            pose_hat = integrate_pose(pose_hat, d[:, ns:ns + 3])
        true_pose = P[ei, ki + K]
        pos_err = (pose_hat[:, :2] - true_pose[:, :2]).norm(dim=1)
        dyaw = torch.atan2(torch.sin(pose_hat[:, 2] - true_pose[:, 2]), torch.cos(pose_hat[:, 2] - true_pose[:, 2]))
        st_err = ((s_hat - S[ei, ki + K]) / sd).norm(dim=1) / ns ** 0.5
        entry = {"n": len(starts), "pos_m": float(pos_err.mean()), "yaw_deg": float(dyaw.abs().mean() * 180 / np.pi),
                 "state_z": float(st_err.mean())}
        for m, name in enumerate(MODE_NAMES):
            sel = first_mode == m
            if int(sel.sum()):
                entry[name] = {"pos_m": float(pos_err[sel].mean()), "yaw_deg": float(dyaw[sel].abs().mean() * 180 / np.pi),
                               "state_z": float(st_err[sel].mean())}
        res[str(K)] = entry
    return res


def report(models: dict[str, Surrogate], ds: Dataset, cfg: SurrogateConfig) -> dict:
    out = {}
    for kind, m in models.items():
        out[kind] = {"train": accuracy(m, ds, "train", cfg.mode_tol), "test": accuracy(m, ds, "test", cfg.mode_tol),
                     "drift_test": drift(m, ds, "test", cfg.drift_k, cfg.mode_tol)}
    return out
