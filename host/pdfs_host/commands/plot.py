"""`pdfs plot LOG -o PNG`: trajectory and target, joint angles, gait and policy actions,
power, speed of one trial."""

from __future__ import annotations


import click

from pdfs_host import cli_options as opt


@opt.command("plot", help="Draw trajectory and target, joint setpoints, gait and policy actions, electrical power "
                          "and speed from a trial log.\n\nLOG: the trial log (.csv or .mcap).")
@click.argument("log", metavar="LOG")
@click.option("-o", "--output", required=True, metavar="PNG", help="image file to write")
def command(**params) -> int:
    return run(opt.as_args(params))


def run(args) -> int:
    from pdfs_host.plotting import plot_log
    from pdfs_host.trial_log import read_log

    out = plot_log(read_log(args.log), args.output)
    print(out)
    return 0
