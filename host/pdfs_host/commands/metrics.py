"""`pdfs metrics LOG`: the trial summary recomputed from a log (the same numbers `pdfs trial` printed)."""

from __future__ import annotations

import json

import click

from pdfs_host import cli_options as opt


@opt.command("metrics", help="Recompute the trial summary from a log written by `pdfs trial --log` (.csv with its "
                             ".meta.json sidecar, or .mcap). Tolerates a log cut short by a crash.\n\n"
                             "LOG: the trial log (.csv or .mcap).")
@click.argument("log", metavar="LOG")
@opt.json_option("the summary")
def command(**params) -> int:
    return run(opt.as_args(params))


def run(args) -> int:
    from pdfs_host.metrics import format_summary, summarize
    from pdfs_host.trial_log import read_log

    summary = summarize(read_log(args.log))
    summary["log"] = args.log
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(f"log              {args.log}")
        print(format_summary(summary))
    return 0
