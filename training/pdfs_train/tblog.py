"""TensorBoard event files from a stage's figures (the SB3 / CleanRL convention).

Every stage that has curves writes them under its run directory, DIR/tb/<stage>/, from the
same lists report.json holds (so the events and the report never disagree, and a stage run on
a Ray worker writes them where its files land):

  surrogate   surrogate/<kind>/<mode>/{train_loss, val_loss} per epoch
  pretrain    pretrain/{return, success, e_pos, pg_loss, v_loss, approx_kl, clipfrac,
              explained_variance, std, lr} against environment steps
  refine      refine/plant/..., refine/surrogate/... the same per update; refine/round/
              {plant_return, plant_success, plant_e_pos, relative_to_stage1} per round: the
              drop at the first plant round and the recovery after it

`tensorboard --logdir OUT` shows a multi-seed run's seeds side by side (OUT/seeds/seed_N/tb).
Without the tensorboard package the stage says so once and writes none.
"""

from __future__ import annotations

import shutil
from pathlib import Path

PPO_TAGS = {"return": "ep_return", "success": "ep_success", "e_pos": "ep_e_pos", "pg_loss": "pg_loss",
            "v_loss": "v_loss", "approx_kl": "approx_kl", "clipfrac": "clipfrac",
            "explained_variance": "explained_variance", "std": "std", "lr": "lr"}


def _writer(logdir: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(log_dir=str(logdir))


def _curve(w, prefix: str, curve: list[dict]) -> None:
    for e in curve:
        for tag, key in PPO_TAGS.items():
            v = e.get(key)
            if v is not None and v == v:   # NaN (explained variance of a constant) left out
                w.add_scalar(f"{prefix}/{tag}", float(v), int(e["env_steps"]))


def write_stage(out: Path, stage: str, res: dict, curves_file: Path | None = None) -> bool:
    """Writes DIR/tb/<stage>/ for the stages with curves; False if tensorboard is missing."""
    if stage not in ("surrogate", "pretrain", "refine"):
        return True
    logdir = Path(out) / "tb" / stage
    shutil.rmtree(logdir, ignore_errors=True)     # a stage run again replaces its events
    w = _writer(logdir)
    if w is None:
        return False
    try:
        if stage == "surrogate" and curves_file is not None and curves_file.exists():
            import json

            for kind, modes in json.loads(curves_file.read_text()).items():
                for mode, hist in modes.items():
                    for epoch, (tr, va) in enumerate(hist):
                        w.add_scalar(f"surrogate/{kind}/{mode}/train_loss", float(tr), epoch)
                        w.add_scalar(f"surrogate/{kind}/{mode}/val_loss", float(va), epoch)
        elif stage == "pretrain":
            _curve(w, "pretrain", res.get("curve") or [])
        elif stage == "refine":
            _curve(w, "refine/plant", res.get("plant_curve") or [])
            _curve(w, "refine/surrogate", res.get("surrogate_curve") or [])
            r_sur = (res.get("transfer") or {}).get("R_sur")
            for r in res.get("rounds") or []:
                for key in ("plant_return", "plant_success", "plant_e_pos"):
                    if r.get(key) is not None:
                        w.add_scalar(f"refine/round/{key}", float(r[key]), int(r["round"]))
                if r_sur and r.get("plant_return") is not None:
                    w.add_scalar("refine/round/relative_to_stage1", float(r["plant_return"]) / abs(r_sur), int(r["round"]))
    finally:
        w.close()
    return True
