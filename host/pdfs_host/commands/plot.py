"""`pdfs plot LOG -o PNG`: trajectory and target, joint angles, gait and policy actions,
power, speed of one trial."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("plot", help="plot a trial log to a PNG",
                              description="Draw trajectory and target, joint setpoints, gait and policy actions, "
                                          "electrical power and speed from a trial log.")
    p.add_argument("log", metavar="LOG", help="trial log (.csv or .mcap)")
    p.add_argument("-o", "--output", required=True, metavar="PNG", help="image file to write")
    p.set_defaults(func=run)


def run(args) -> int:
    from pdfs_host.plotting import plot_log
    from pdfs_host.trial_log import read_log

    out = plot_log(read_log(args.log), args.output)
    print(out)
    return 0
