"""`pdfs trial`: run one timed trial on the board (or the emulator) and log it; a thin wrapper
over `pdfs_host.trial_session` (the session itself) and `pdfs_host.metrics` (the summary).
"""

from __future__ import annotations

import json
import sys

import click

from pdfs_host import cli_options as opt
from pdfs_host.console import note, warn
from pdfs_host.errors import EXIT_INTERRUPTED, EXIT_USAGE, PdfsError
from pdfs_host.protocol.codes import Mode
from pdfs_host.trial_session import (DEFAULT_GAIT, EXIT_TRIAL_ABORTED, MODES, TrialArgs, parse_gait, parse_target,
                                     resolve_tracker, trial)


@opt.command("trial", help="Run a timed trial: handshake, start, relay tracker fixes, log every telemetry frame and "
                           "fix as it arrives (crash-safe), end with the summary (e_pos, COT, energy, ...).")
@opt.port_option()
@click.option("--log", required=True, metavar="FILE", help="trial log: .csv (plus a .meta.json sidecar) or .mcap")
@click.option("--target", required=True, metavar="X[,Y]",
              help="target in the trial frame, metres: X ahead of the fish's start pose, Y to its left (default 0)")
@click.option("--horizon", required=True, type=float, metavar="T", help="trial duration, seconds (1..120)")
@click.option("--mode", type=click.Choice(sorted(MODES)), default="onboard",
              help="onboard: the board's int8 policy decides (default); host: the float ONNX policy runs here "
                   "($PDFS_HOST_POLICY or models/policy.onnx); open-loop: hold --gait")
@click.option("--gait", metavar="F,A",
              help=f"open-loop gait: frequency Hz (1..5), amplitude deg (10..30); default "
                   f"{DEFAULT_GAIT[0]:g},{DEFAULT_GAIT[1]:g}")
@click.option("--tracker", metavar="URL",
              help="tracker stream to receive, udp://HOST:PORT (found automatically for the emulator)")
@opt.json_option("the summary")
def command(**params) -> int:
    return run(opt.as_args(params))


def check_args(args) -> TrialArgs:
    mode = MODES[args.mode]
    if not (1.0 <= args.horizon <= 120.0):
        raise PdfsError(f"--horizon {args.horizon:g} s is outside 1..120 s", hint="the board accepts 1 to 120 s",
                        exit_code=EXIT_USAGE)
    if args.gait is not None and mode != Mode.OPEN_LOOP:
        raise PdfsError("--gait only applies to --mode open-loop",
                        hint="onboard and host modes let the policy choose the gait", exit_code=EXIT_USAGE)
    gait = parse_gait(args.gait) if args.gait else DEFAULT_GAIT
    return TrialArgs(port=args.port, log=args.log, target=parse_target(args.target), horizon_s=args.horizon,
                     mode=mode, gait=gait, tracker=args.tracker, json=args.json)


def run(args) -> int:
    from pdfs_host.metrics import format_summary

    from pdfs_host.device import Device
    from pdfs_host.tracker import parse_url

    # checks in the order a user fixes things: the options, then the port, then the tracker
    ta = check_args(args)
    if ta.tracker:
        parse_url(ta.tracker)  # a malformed URL fails before the port is touched
    dev = Device.open(ta.port)
    try:
        result = trial(ta, resolve_tracker(ta.port, ta.tracker), device=dev)
    finally:
        dev.close()
    outcome = result.outcome
    if result.summary is None:
        # no trial in the log (it failed or was interrupted before the start): say why
        if outcome.interrupted:
            note(f"interrupted before the trial started; the log {ta.log} holds what arrived")
            return EXIT_INTERRUPTED
        if outcome.failure:
            raise PdfsError(outcome.failure, hint=outcome.hint) from None
        raise result.log_error
    summary = result.summary
    if summary["fixes"] and summary["duration_s"] > 0:
        fix_rate = summary["fixes"] / summary["duration_s"]
        if fix_rate < 20.0:
            warn(f"the tracker delivered {fix_rate:.1f} fixes/s, below the 20 Hz the board expects")
    if ta.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(f"log              {ta.log}")
        print(format_summary(summary))
    sys.stdout.flush()
    if outcome.interrupted:
        note("interrupted: the fish was stopped; the log is complete up to here")
        return EXIT_INTERRUPTED
    if outcome.failure:
        raise PdfsError(outcome.failure, hint=outcome.hint, exit_code=EXIT_TRIAL_ABORTED)
    return 0
