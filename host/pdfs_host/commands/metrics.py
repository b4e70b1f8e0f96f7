"""`pdfs metrics LOG`: the trial summary recomputed from a log (the same numbers `pdfs trial` printed)."""

from __future__ import annotations

import json


def register(subparsers) -> None:
    p = subparsers.add_parser("metrics", help="recompute a trial's summary (e_pos, COT, ...) from its log",
                              description="Recompute the trial summary from a log written by `pdfs trial --log` "
                                          "(.csv with its .meta.json sidecar, or .mcap). Tolerates a log cut "
                                          "short by a crash.")
    p.add_argument("log", metavar="LOG", help="trial log (.csv or .mcap)")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.set_defaults(func=run)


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
