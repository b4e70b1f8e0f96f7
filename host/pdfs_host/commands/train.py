"""`pdfs train STAGE --config NAME|FILE --out DIR [--seed N]`: the PD-FS training pipeline.

Stages (docs/training.md): `dataset` (record plant transitions), `surrogate` (partitioned and
global surrogates + accuracy), `pretrain` (PPO stage 1 on the surrogate), `refine` (stage 2 on
the reference plant, Algorithm 2), `export` (policy artifacts via `pdfs_train.export`),
`evaluate` (the plant task distribution, with baselines), `all` (those in order), and
`plant_only` (PPO on the plant alone to the success criterion, the Table 2 comparison).
Each run writes DIR/report.json. Needs the training extra (torch): pip install -e '.[train]'.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pdfs_host.errors import PdfsError

STAGES = ("dataset", "surrogate", "pretrain", "refine", "export", "evaluate", "plant_only", "all")


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="run the PD-FS training pipeline (dataset, surrogate, PPO, export)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("stage", choices=STAGES, metavar="STAGE", help=f"one of: {', '.join(STAGES)}")
    p.add_argument("--config", default="quick", metavar="NAME|FILE",
                   help="a preset (quick, full) or a JSON/TOML file (default: quick)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="run directory (created if needed)")
    p.add_argument("--seed", type=int, default=None, metavar="N", help="override the config's seed")
    p.set_defaults(func=run)


def run(args) -> int:
    try:
        import torch  # noqa: F401
    except ImportError:
        raise PdfsError("PyTorch is not installed; training needs it",
                        hint="install the training extra: pip install -e '.[train]'") from None
    from pdfs_train.config import ConfigError, load_config
    from pdfs_train.pipeline import PipelineError, run_stage

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        raise PdfsError(str(exc), hint="see docs/training.md, section Configuration") from None
    if args.seed is not None:
        if args.seed < 0:
            raise PdfsError(f"--seed {args.seed} is negative", hint="use a non-negative integer")
        cfg.seed = int(args.seed)
    try:
        report = run_stage(args.stage, cfg, args.out, log=lambda line: print(line, file=sys.stderr, flush=True))
    except (PipelineError, ConfigError) as exc:
        raise PdfsError(str(exc), hint=getattr(exc, "hint", None)) from None
    print(f"{args.out / 'report.json'}: stages {', '.join(report.get('stages_run', []))}")
    return 0
