"""`pdfs plant`: the reference plant (training/pdfs_train/plant, docs/plant.md).

    pdfs plant sweep [--json] [--f LIST] [--amp LIST] [--duration S] [--seed N] [--flow SPEC]

`sweep` runs the fish at steady gaits over a grid of frequency (Hz) and joint amplitude (deg)
and prints speed, electrical power, cost of transport and Strouhal number: a table on stdout,
or with --json a JSON list of rows (f_hz, amp_deg, speed_m_s, speed_bl_s, power_w, cot,
strouhal, tail_pp_m, head_yaw_pp_deg, joint_amp_deg, settled). Progress goes to stderr.
"""

from __future__ import annotations

import json
import math
import sys
import time

from pdfs_host.errors import PdfsError


def register(subparsers) -> None:
    p = subparsers.add_parser("plant", help="the reference plant: steady-gait sweep (speed, power, COT, St)",
                              description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="plant_cmd", metavar="SUBCOMMAND")
    s = sub.add_parser("sweep", help="speed, power, COT and Strouhal number over a grid of (f, A)")
    s.add_argument("--json", action="store_true", help="print a JSON list of rows instead of a table")
    s.add_argument("--f", default="1,2,3,4,5", metavar="LIST",
                   help="comma-separated frequencies, Hz, in 1..5 (default 1,2,3,4,5)")
    s.add_argument("--amp", default="10,20,30", metavar="LIST",
                   help="comma-separated joint amplitudes, deg, in 10..30 (default 10,20,30)")
    s.add_argument("--duration", type=float, default=8.0, metavar="S",
                   help="seconds of steady swimming per gait after the warm-up, measured over the "
                        "second half (default 8, at least 2)")
    s.add_argument("--seed", type=int, default=0, metavar="N", help="seed (default 0)")
    s.add_argument("--flow", default="", metavar="SPEC",
                   help="flow perturbations, e.g. 'inflow=0.05,gust=0.2' (docs/plant.md; default still water)")
    s.set_defaults(func=run_sweep)
    p.set_defaults(func=lambda args: _no_subcommand(p))


def _no_subcommand(p) -> int:
    raise PdfsError("`pdfs plant` needs a subcommand", hint="try `pdfs plant sweep`; see `pdfs plant --help`",
                    exit_code=2)


def _floats(text: str, what: str, lo: float, hi: float) -> list[float]:
    out = []
    for tok in text.split(","):
        tok = tok.strip()
        if not tok:
            continue
        try:
            v = float(tok)
        except ValueError:
            raise PdfsError(f"--{what}: {tok!r} is not a number",
                            hint=f"give a comma-separated list, e.g. --{what} {lo:g},{hi:g}", exit_code=2) from None
        if not math.isfinite(v) or not lo <= v <= hi:
            raise PdfsError(f"--{what}: {tok} is outside the action range {lo:g}..{hi:g}",
                            hint=f"use values from {lo:g} to {hi:g}", exit_code=2)
        out.append(v)
    if not out:
        raise PdfsError(f"--{what} is empty", hint=f"give at least one value, e.g. --{what} {lo:g}", exit_code=2)
    return out


def run_sweep(args) -> int:
    freqs = _floats(args.f, "f", 1.0, 5.0)
    amps = _floats(args.amp, "amp", 10.0, 30.0)
    if not math.isfinite(args.duration) or args.duration < 2.0:
        raise PdfsError(f"--duration {args.duration:g} is too short",
                        hint="give at least 2 s of steady swimming (default 8)", exit_code=2)
    if args.seed < 0:
        raise PdfsError(f"--seed {args.seed} is negative", hint="give a non-negative integer", exit_code=2)
    from pdfs_train.plant import FlowSpec
    from pdfs_train.plant.flow import FlowSpecError
    from pdfs_train.plant.sweep import format_table, sweep

    try:
        flow = FlowSpec.parse(args.flow)
    except FlowSpecError as exc:
        raise PdfsError(f"--flow: {exc}", hint="see docs/plant.md, 'Flow perturbations'", exit_code=2) from None
    t0 = time.perf_counter()
    print(f"pdfs plant sweep: {len(freqs) * len(amps)} gaits, {args.duration:g} s each "
          f"(+ warm-up), flow {flow.to_string()}", file=sys.stderr)
    rows = sweep(freqs, amps, duration=args.duration, seed=args.seed, flow=flow)
    print(f"pdfs plant sweep: done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(format_table(rows))
    return 0
