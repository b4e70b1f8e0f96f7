"""`pdfs train STAGE --config NAME|FILE --out DIR [--seed N]`: the PD-FS training pipeline.

`pdfs train all --seeds N|A-B [--workers W] [--ray ADDRESS] [--resume]` trains several seeds on
one dataset and surrogate (Ray tasks where Ray is installed) and exports the one that did best
on held-out validation trials on the plant (pdfs_train.multiseed); `pdfs train plot DIR` draws a run's
curves as PNGs, one figure per stage, seeds overlaid.

Stages (docs/training.md): `dataset` (record plant transitions), `surrogate` (partitioned and
global surrogates + accuracy), `pretrain` (PPO stage 1 on the surrogate), `refine` (stage 2 on
the reference plant, Algorithm 2), `export` (policy artifacts via `pdfs_train.export`),
`evaluate` (the plant task distribution, with baselines), `all` (those in order), and
`plant_only` (PPO on the plant alone to the success criterion, the Table 2 comparison).
Each run writes DIR/report.json. Needs the training extra (torch): pip install -e '.[train]'.
"""

from __future__ import annotations

import signal

import click

from pdfs_host import cli_options as opt
from pdfs_host.console import note
from pdfs_host.errors import EXIT_INTERRUPTED, PdfsError

STAGES = ("dataset", "surrogate", "pretrain", "refine", "export", "evaluate", "plant_only", "all", "plot")


@opt.command("train", help=__doc__.split("\n\n")[0] + f"\n\nSTAGE: one of {', '.join(STAGES)}. DIR: the run "
                                                          "directory of `plot`.")
@click.argument("stage", type=click.Choice(STAGES), metavar="STAGE")
@click.argument("dir", required=False, type=opt.PATH, default=None, metavar="[DIR]")
@click.option("--config", default="quick", metavar="NAME|FILE",
              help="a preset (quick, full) or a JSON/TOML file (default: quick)")
@click.option("--out", type=opt.PATH, metavar="DIR", help="run directory (created if needed)")
@opt.seed_option("override the config's seed", default=None)
@click.option("--seeds", default=None, metavar="N|A-B",
              help="with `all`: train seeds 0..N-1 (or A..B) on one dataset and surrogate, export the best")
@click.option("--workers", type=int, default=None, metavar="W",
              help="Ray workers for the seeds, the dataset's episodes, the surrogate's baselines, the plant shards "
                   "and the evaluation's conditions (default: every CPU; 1: no Ray)")
@click.option("--ray", default=None, metavar="ADDRESS", help="join the Ray cluster at HOST:PORT (`ray start --head`)")
@click.option("--resume", is_flag=True, help="with --seeds: keep the seeds already finished in DIR")
def command(**params) -> int:
    return run(opt.as_args(params))


def _log(line: str) -> None:
    note(line, who=None)


def run(args) -> int:
    if args.stage == "plot":
        return _plot(args)
    if args.out is None:
        raise PdfsError(f"pdfs train {args.stage} needs --out DIR", hint="the run directory, e.g. --out runs/quick")
    multi = args.seeds is not None
    if multi and args.stage != "all":
        raise PdfsError(f"--seeds goes with `pdfs train all`, not `{args.stage}`", hint="pdfs train all --seeds 4 --out DIR")
    if multi and args.seed is not None:
        raise PdfsError("--seed and --seeds together", hint="--seeds A-A trains the one seed A")
    if args.resume and not multi:
        raise PdfsError("--resume goes with --seeds", hint="pdfs train all --seeds N --out DIR --resume")
    if (args.workers is not None or args.ray) and args.stage not in ("all", "dataset", "surrogate", "refine", "evaluate"):
        raise PdfsError(f"--workers and --ray split the dataset, the surrogate's baselines, the plant shards, "
                        f"the evaluation's conditions and the seeds, not `{args.stage}`",
                        hint="use them with `pdfs train all`, `dataset`, `surrogate`, `refine` or `evaluate`")
    try:
        import torch  # noqa: F401
    except ImportError:
        raise PdfsError("PyTorch is not installed; training needs it",
                        hint="install the training extra: pip install -e '.[train]'") from None
    from pdfs_train.config import ConfigError, load_config
    from pdfs_train.pipeline import PipelineError, run_stage
    from pdfs_train.workers import WorkersError, make_pool

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        raise PdfsError(str(exc), hint="see docs/training.md, section Configuration") from None
    if args.seed is not None:
        cfg.seed = int(args.seed)
    pool = term = None
    try:
        seeds = None
        if multi:
            from pdfs_train.multiseed import parse_seeds

            seeds = parse_seeds(args.seeds)
        if args.workers is not None or args.ray or multi:
            pool = make_pool(args.workers, args.ray, log=_log)
        term = _term_as_interrupt()   # after ray.init, which installs a handler of its own
        if multi:
            from pdfs_train.multiseed import train_seeds

            report = train_seeds(cfg, args.out, seeds, pool, log=_log, resume=args.resume)
        else:
            report = run_stage(args.stage, cfg, args.out, log=_log, pool=pool)
    except KeyboardInterrupt:
        if not multi:
            raise
        from pdfs_train.multiseed import finished_seeds

        done = finished_seeds(args.out, cfg, seeds)
        raise PdfsError(f"interrupted; {len(done)} of {len(seeds)} seeds finished and kept in {args.out / 'seeds'}",
                        hint=f"go on with: pdfs train all --seeds {args.seeds} --config {args.config} "
                             f"--out {args.out} --resume", exit_code=EXIT_INTERRUPTED) from None
    except (PipelineError, ConfigError, WorkersError) as exc:
        raise PdfsError(str(exc), hint=getattr(exc, "hint", None)) from None
    finally:
        if term is not None:
            signal.signal(signal.SIGTERM, term)
        if pool is not None:
            pool.close()
    if multi:
        print(f"{args.out / 'report.json'}: seeds {', '.join(report['seeds'])}, chosen {report['chosen']['seed']}, "
              f"stages {', '.join(report.get('stages_run', []))}")
    else:
        print(f"{args.out / 'report.json'}: stages {', '.join(report.get('stages_run', []))}")
    return 0


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _term_as_interrupt():
    """SIGTERM (a scheduler's stop, `timeout`, `kill`) ends the run as Ctrl-C does: the running
    tasks cancelled, Ray stopped, the finished seeds named, exit 130. Ray's own handler (from
    ray.init) would abort the driver with a stack dump instead. Returns the previous handler."""
    return signal.signal(signal.SIGTERM, _raise_interrupt)


def _plot(args) -> int:
    d = args.dir or args.out
    if d is None:
        raise PdfsError("pdfs train plot needs the run directory", hint="pdfs train plot runs/quick")
    from pdfs_train.plots import PlotError, plot_run

    try:
        paths = plot_run(d)
    except PlotError as exc:
        raise PdfsError(str(exc), hint=exc.hint) from None
    for p in paths:
        print(p)
    return 0
