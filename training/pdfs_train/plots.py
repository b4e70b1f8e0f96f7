"""`pdfs train plot DIR`: a run's learning curves as PNGs, one figure per stage, seeds overlaid.

The curves are those of report.json (the TensorBoard events hold the same, `pdfs_train.tblog`):
DIR/report.json and, for a multi-seed run, DIR/seeds/seed_N/report.json. Writes

  DIR/plots/surrogate.png   train and validation loss per epoch, one panel per mode
  DIR/plots/pretrain.png    stage 1: return, success, e_pos against surrogate steps
  DIR/plots/refine.png      the refinement on the plant: return (with stage 1's final return
                            as a dashed line: the drop and the recovery), success, e_pos
"""

from __future__ import annotations

import json
from pathlib import Path


class PlotError(RuntimeError):
    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message)
        self.hint = hint


def _seed_reports(d: Path, top: dict) -> dict[str, dict]:
    """The seeds the top report names (a directory may hold others from an earlier run)."""
    out = {}
    for seed in sorted(top.get("seeds", {}), key=int):
        p = d / top["seeds"][seed]["dir"] / "report.json"
        if p.exists():
            out[f"seed {seed}"] = json.loads(p.read_text())
    return out


def _xy(curve, key):
    pts = [(c["env_steps"], c[key]) for c in curve if c.get(key) is not None]
    return [p[0] for p in pts], [p[1] for p in pts]


def plot_run(d) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(d)
    if not (d / "report.json").exists():
        raise PlotError(f"{d / 'report.json'} does not exist", hint="plot a run directory of `pdfs train`")
    top = json.loads((d / "report.json").read_text())
    runs = _seed_reports(d, top) or {f"seed {top.get('config', {}).get('seed', 0)}": top}
    chosen = (top.get("chosen") or {}).get("seed")
    out = d / "plots"
    out.mkdir(exist_ok=True)
    written = []

    curves_file = d / "surrogate_curves.json"
    if curves_file.exists():
        curves = json.loads(curves_file.read_text())
        modes = list(next(iter(curves.values())))
        fig, axes = plt.subplots(1, len(modes), figsize=(4 * len(modes), 3.2), squeeze=False)
        for ax, mode in zip(axes[0], modes):
            for kind, per_mode in curves.items():
                hist = per_mode.get(mode) or []
                ep = list(range(1, len(hist) + 1))
                line, = ax.plot(ep, [h[0] for h in hist], label=f"{kind} train")
                ax.plot(ep, [h[1] for h in hist], "--", color=line.get_color(), label=f"{kind} val")
            ax.set_title(f"surrogate, mode {mode}")
            ax.set_xlabel("epoch")
            ax.set_yscale("log")
        axes[0][0].set_ylabel("loss (0.7 MSE + 0.3 MAE, sd units)")
        axes[0][-1].legend(fontsize=7)
        fig.tight_layout()
        written.append(_save(fig, out / "surrogate.png", plt))

    panels = (("ep_return", "return"), ("ep_success", "success"), ("ep_e_pos", "e_pos (m)"))
    for stage, key, xlabel in (("pretrain", "curve", "surrogate env steps"),
                               ("refine", "plant_curve", "plant env steps")):
        have = {name: r["stages"][stage] for name, r in runs.items() if stage in r.get("stages", {})}
        if not have:
            continue
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
        for name, st in have.items():
            bold = chosen is not None and name == f"seed {chosen}"
            label = name + (" (chosen)" if bold else "")
            for ax, (k, _) in zip(axes, panels):
                x, y = _xy(st.get(key) or [], k)
                line, = ax.plot(x, y, ".-", ms=3, lw=2.2 if bold else 1.0, label=label)
                if stage == "refine" and k == "ep_return" and (st.get("transfer") or {}).get("R_sur") is not None:
                    ax.axhline(st["transfer"]["R_sur"], ls="--", lw=0.8, color=line.get_color())
        for ax, (_, title) in zip(axes, panels):
            ax.set_title(f"{stage}: {title}")
            ax.set_xlabel(xlabel)
        if stage == "refine":
            axes[0].set_title("refine: plant return (dashed: stage 1's final)")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        written.append(_save(fig, out / f"{stage}.png", plt))
    if not written:
        raise PlotError(f"{d} holds no curves yet", hint="run `pdfs train surrogate` or `pretrain` there first")
    return written


def _save(fig, path: Path, plt) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
