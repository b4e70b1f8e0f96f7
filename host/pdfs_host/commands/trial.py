"""`pdfs trial`: run one timed trial on the board (or the emulator) and log it; a thin wrapper
over `pdfs_host.trial_session` (the session itself) and `pdfs_host.metrics` (the summary).
"""

from __future__ import annotations

import json
import sys

from pdfs_host.errors import PdfsError
from pdfs_host.protocol.codes import Mode
from pdfs_host.trial_session import (DEFAULT_GAIT, EXIT_INTERRUPTED, EXIT_TRIAL_ABORTED, MODES, TrialArgs,
                                     parse_gait, parse_target, resolve_tracker, trial)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "trial", help="run a timed trial on the board or emulator and log it",
        description="Run a timed trial: handshake, start, relay tracker fixes, log every telemetry frame "
                    "and fix as it arrives (crash-safe), end with the summary (e_pos, COT, energy, ...).")
    p.add_argument("--port", required=True, help="serial device path or pyserial URL (socket://HOST:PORT)")
    p.add_argument("--log", required=True, metavar="FILE",
                   help="trial log: .csv (plus a .meta.json sidecar) or .mcap")
    p.add_argument("--target", required=True, metavar="X[,Y]",
                   help="target in the trial frame, metres: X ahead of the fish's start pose, Y to its left (default 0)")
    p.add_argument("--horizon", required=True, type=float, metavar="T", help="trial duration, seconds (1..120)")
    p.add_argument("--mode", choices=sorted(MODES), default="onboard",
                   help="onboard: the board's int8 policy decides (default); host: the float ONNX policy runs here "
                        "($PDFS_HOST_POLICY or models/policy.onnx); open-loop: hold --gait")
    p.add_argument("--gait", metavar="F,A",
                   help=f"open-loop gait: frequency Hz (1..5), amplitude deg (10..30); default {DEFAULT_GAIT[0]:g},{DEFAULT_GAIT[1]:g}")
    p.add_argument("--tracker", metavar="URL",
                   help="tracker stream to receive, udp://HOST:PORT (found automatically for the emulator)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON document on stdout")
    p.set_defaults(func=run)


def check_args(args) -> TrialArgs:
    mode = MODES[args.mode]
    if not (1.0 <= args.horizon <= 120.0):
        raise PdfsError(f"--horizon {args.horizon:g} s is outside 1..120 s", hint="the board accepts 1 to 120 s",
                        exit_code=2)
    if args.gait is not None and mode != Mode.OPEN_LOOP:
        raise PdfsError("--gait only applies to --mode open-loop",
                        hint="onboard and host modes let the policy choose the gait", exit_code=2)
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
            print(f"pdfs: interrupted before the trial started; the log {ta.log} holds what arrived",
                  file=sys.stderr)
            return EXIT_INTERRUPTED
        if outcome.failure:
            raise PdfsError(outcome.failure, hint=outcome.hint) from None
        raise result.log_error
    summary = result.summary
    if summary["fixes"] and summary["duration_s"] > 0:
        fix_rate = summary["fixes"] / summary["duration_s"]
        if fix_rate < 20.0:
            print(f"pdfs: warning: the tracker delivered {fix_rate:.1f} fixes/s, below the 20 Hz the board expects",
                  file=sys.stderr)
    if ta.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(f"log              {ta.log}")
        print(format_summary(summary))
    sys.stdout.flush()
    if outcome.interrupted:
        print("pdfs: interrupted: the fish was stopped; the log is complete up to here", file=sys.stderr)
        return EXIT_INTERRUPTED
    if outcome.failure:
        raise PdfsError(outcome.failure, hint=outcome.hint, exit_code=EXIT_TRIAL_ABORTED)
    return 0
