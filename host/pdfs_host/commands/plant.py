"""`pdfs plant`: the reference plant (plant/pdfs_plant, docs/plant.md).

    pdfs plant sweep [--json] [--f LIST] [--amp LIST] [--duration S] [--seed N] [--flow SPEC] [--plant FILE]
    pdfs plant fit LOG... --out FILE [--json] [--flow SPEC] [--params LIST] [--plant FILE] [--seed N]

`sweep` runs the fish at steady gaits over a grid of frequency (Hz) and joint amplitude (deg)
and prints speed, electrical power, cost of transport and Strouhal number: a table on stdout,
or with --json a JSON list of rows (f_hz, amp_deg, speed_m_s, speed_bl_s, power_w, cot,
strouhal, tail_pp_m, head_yaw_pp_deg, joint_amp_deg, settled). Progress goes to stderr.

`fit` identifies the plant's uncertain constants from trial logs (pdfs_plant.fit): each
log's joint setpoints are replayed through the plant and the mismatch in tracked motion, IMU
and power is minimised; it prints each value with its uncertainty, the residuals before and
after, and writes a PlantParams overrides TOML (`--json`: the same as one JSON document).
--plant FILE (both): start from these PlantParams overrides (docs/plant.md, "Fitting").
"""

from __future__ import annotations

import json
import math
import time

import click

from pdfs_core.spec import act_v1
from pdfs_host import cli_options as opt
from pdfs_host.console import note
from pdfs_host.errors import EXIT_USAGE, PdfsError


@opt.group("plant", help=__doc__.split("\n\n")[0], invoke_without_command=True,
           subcommand_metavar="SUBCOMMAND [ARGS]...")
@click.pass_context
def command(ctx: click.Context) -> None:
    if ctx.invoked_subcommand is None:
        raise PdfsError("`pdfs plant` needs a subcommand", hint="try `pdfs plant sweep`; see `pdfs plant --help`",
                        exit_code=EXIT_USAGE)


@command.command("sweep", short_help="speed, power, COT and Strouhal number over a grid of (f, A)",
                 help="Speed, electrical power, cost of transport and Strouhal number of the reference plant at "
                      "steady gaits over a grid of frequency (Hz) and joint amplitude (deg).")
@opt.json_option("the rows (a list)")
@click.option("--f", default="1,2,3,4,5", metavar="LIST",
              help="comma-separated frequencies, Hz, in 1..5 (default 1,2,3,4,5)")
@click.option("--amp", default="10,20,30", metavar="LIST",
              help="comma-separated joint amplitudes, deg, in 10..30 (default 10,20,30)")
@click.option("--duration", type=float, default=8.0, metavar="S",
              help="seconds of steady swimming per gait after the warm-up, measured over the second half (default 8, "
                   "at least 2)")
@opt.seed_option("seed (default 0)")
@click.option("--flow", default="", metavar="SPEC",
              help="flow perturbations, e.g. 'inflow=0.05,gust=0.2' (docs/plant.md; default still water)")
@click.option("--plant", type=opt.PATH, default=None, metavar="FILE",
              help="PlantParams overrides TOML (e.g. written by `pdfs plant fit`; default the shipped plant)")
def sweep_command(**params) -> int:
    return run_sweep(opt.as_args(params))


@command.command("fit", short_help="fit the plant's constants to trial logs (writes a PlantParams overrides TOML)",
                 help="Fit the plant's uncertain constants to trial logs and write them as a PlantParams overrides "
                      "TOML (docs/plant.md, 'Fitting the plant to a fish').\n\nLOG...: trial logs (.csv or .mcap, "
                      "any mode).")
@click.argument("logs", nargs=-1, required=True, type=opt.PATH, metavar="LOG...")
@click.option("--out", type=opt.PATH, required=True, metavar="FILE", help="the overrides TOML to write")
@opt.json_option("the result")
@click.option("--flow", default="", metavar="SPEC",
              help="the tank's flow during the trials, e.g. 'inflow=0.05' (default still water)")
@click.option("--params", default=None, metavar="LIST",
              help="comma-separated PlantParams fields to fit (default drag_scale, thrust_factor, added_mass_factor, "
                   "servo_kp_nm_rad, electronics_idle_w)")
@click.option("--plant", type=opt.PATH, default=None, metavar="FILE",
              help="start from these PlantParams overrides (default the shipped plant)")
@opt.seed_option("seed of the replay's flow (default 0)")
@click.option("--max-evals", type=int, default=40, metavar="N", help="most evaluations of the optimiser (default 40)")
def fit_command(**params) -> int:
    return run_fit(opt.as_args(params))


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
                            hint=f"give a comma-separated list, e.g. --{what} {lo:g},{hi:g}", exit_code=EXIT_USAGE) from None
        if not math.isfinite(v) or not lo <= v <= hi:
            raise PdfsError(f"--{what}: {tok} is outside the action range {lo:g}..{hi:g}",
                            hint=f"use values from {lo:g} to {hi:g}", exit_code=EXIT_USAGE)
        out.append(v)
    if not out:
        raise PdfsError(f"--{what} is empty", hint=f"give at least one value, e.g. --{what} {lo:g}", exit_code=EXIT_USAGE)
    return out


def run_sweep(args) -> int:
    freqs = _floats(args.f, "f", act_v1.F_MIN, act_v1.F_MAX)
    amps = _floats(args.amp, "amp", act_v1.A_MIN_DEG, act_v1.A_MAX_DEG)
    if not math.isfinite(args.duration) or args.duration < 2.0:
        raise PdfsError(f"--duration {args.duration:g} is too short",
                        hint="give at least 2 s of steady swimming (default 8)", exit_code=EXIT_USAGE)
    from pdfs_plant import FlowSpec
    from pdfs_plant.flow import FlowSpecError
    from pdfs_plant.sweep import format_table, sweep

    try:
        flow = FlowSpec.parse(args.flow)
    except FlowSpecError as exc:
        raise PdfsError(f"--flow: {exc}", hint="see docs/plant.md, 'Flow perturbations'", exit_code=EXIT_USAGE) from None
    params = _plant_params(args.plant)
    t0 = time.perf_counter()
    note(f"{len(freqs) * len(amps)} gaits, {args.duration:g} s each (+ warm-up), flow {flow.to_string()}",
         who="pdfs plant sweep")
    rows = sweep(freqs, amps, duration=args.duration, seed=args.seed, flow=flow, params=params)
    note(f"done in {time.perf_counter() - t0:.1f} s", who="pdfs plant sweep")
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(format_table(rows))
    return 0


def _plant_params(path):
    """PlantParams from an overrides file (None: the shipped plant); one error line if bad."""
    if path is None:
        return None
    from pdfs_plant.overrides import OverridesError, load_overrides

    try:
        return load_overrides(path).params()
    except OverridesError as exc:
        raise PdfsError(f"--plant: {exc}", hint="docs/plant.md, 'Fitting the plant to a fish', lists the keys",
                        exit_code=EXIT_USAGE) from None


def _fmt_value(v: float) -> str:
    return f"{v:.4g}"


def run_fit(args) -> int:
    try:
        import scipy  # noqa: F401
    except ImportError:
        raise PdfsError("`pdfs plant fit` needs scipy", hint="run `bash scripts/setup.sh` (installs the train extra)") from None
    from pdfs_host.log_series import series_from_log
    from pdfs_plant import FlowSpec
    from pdfs_plant.fit import BIAS_NAMES, FIT_DEFAULT, FITTABLE, UNITS, fit
    from pdfs_plant.flow import FlowSpecError
    from pdfs_plant.overrides import format_overrides

    names = list(FIT_DEFAULT) if args.params is None else [n.strip() for n in args.params.split(",") if n.strip()]
    bad = [n for n in names if n not in FITTABLE]
    if bad or not names:
        raise PdfsError(f"--params: {', '.join(bad) or '(empty)'} cannot be fitted",
                        hint=f"choose from {', '.join(FITTABLE)}", exit_code=EXIT_USAGE)
    try:
        flow = FlowSpec.parse(args.flow)
    except FlowSpecError as exc:
        raise PdfsError(f"--flow: {exc}", hint="see docs/plant.md, 'Flow perturbations'", exit_code=EXIT_USAGE) from None
    if flow.gust_frac is not None or flow.lateral_hz is not None or flow.jets:
        raise PdfsError(f"--flow {args.flow}: only a steady inflow can be replayed",
                        hint="gusts and the wave-maker are random (their realisation is not in the log), a jet's "
                             "time is not the log's; give the tank's mean current, e.g. --flow inflow=0.05",
                        exit_code=EXIT_USAGE)
    if args.max_evals < 1:
        raise PdfsError(f"--max-evals {args.max_evals}: must be >= 1", exit_code=EXIT_USAGE)
    if not args.out.parent.exists():
        raise PdfsError(f"the folder of --out {args.out} does not exist", hint=f"create {args.out.parent} first",
                        exit_code=EXIT_USAGE)
    base = _plant_params(args.plant)
    series = [series_from_log(p) for p in args.logs]
    t0 = time.perf_counter()
    say = lambda text: note(text, who="pdfs plant fit")  # noqa: E731
    say(f"{len(series)} logs, {sum(s.t[-1] - s.t[0] for s in series):.1f} s of telemetry; fitting {', '.join(names)}")
    try:
        res = fit(series, names=names, base=base, flow=flow if flow.to_string() != "none" else None, seed=args.seed,
                  max_nfev=args.max_evals, log=say)
    except ValueError as exc:
        raise PdfsError(str(exc), hint="docs/plant.md, 'Fitting the plant to a fish', says which trials inform what",
                        exit_code=EXIT_USAGE) from None
    say(f"done in {time.perf_counter() - t0:.1f} s ({res.nfev} evaluations; {res.message})")
    fitted = {n: res.values[n] for n in res.names}
    comments = {n: f"+- {res.sigma[n]:.2g} (1 sigma)" + (", weakly informed" if n in res.weak else "")
                for n in res.names}
    imu = {k: [round(v, 6) for v in res.imu[k]] for k in BIAS_NAMES}
    header = [f"PlantParams overrides fitted by pdfs plant fit from {len(series)} trial logs:"]
    header += [f"  {lg['log']}" for lg in res.logs]
    header += [f"flow during the trials: {flow.to_string()}"]
    header += [f"not informed by these logs (kept at the prior): {n} ({why})" for n, why in res.not_informed.items()]
    header += [f"FLAGGED {name}: {why}" for name, why in res.flagged.items()]
    for name, why in res.flagged.items():
        say(f"warning: {name}: {why}")
    args.out.write_text(format_overrides(fitted, imu, comments, header))
    doc = {"values": fitted, "sigma": res.sigma, "prior": res.prior, "not_informed": res.not_informed,
           "weak": list(res.weak), "flagged": res.flagged, "imu": res.imu, "imu_sigma": res.imu_sigma,
           "residuals": {"before": res.rms_before, "after": res.rms_after, "units": UNITS},
           "cost": {"before": res.cost_before, "after": res.cost_after}, "logs": res.logs, "evaluations": res.nfev,
           "out": str(args.out)}
    if args.json:
        print(json.dumps(doc, indent=1))
        return 0
    print(f"{'constant':<22} {'prior':>9} {'fitted':>9} {'+- 1 sigma':>10}  status")
    for n in names:
        if n in res.not_informed:
            print(f"{n:<22} {_fmt_value(res.prior[n]):>9} {'-':>9} {'-':>10}  not informed: {res.not_informed[n]}")
        else:
            print(f"{n:<22} {_fmt_value(res.prior[n]):>9} {_fmt_value(res.values[n]):>9} "
                  f"{_fmt_value(res.sigma[n]):>10}  {'weakly informed' if n in res.weak else 'fitted'}")
    for k in BIAS_NAMES:
        vals = ", ".join(f"{v:+.4f}" for v in res.imu[k])
        sig = ", ".join(f"{v:.1e}" for v in res.imu_sigma[k])
        print(f"imu.{k:<18} [{vals}] +- [{sig}]")
    print(f"\n{'residual (RMS)':<22} {'before':>9} {'after':>9}  unit")
    for c, v in res.rms_before.items():
        print(f"{c:<22} {v:>9.4f} {res.rms_after[c]:>9.4f}  {UNITS[c]}")
    for lg in res.logs:
        extra = f", first {lg['skipped_s']:g} s left out (moving at the start)" if lg["skipped_s"] else ""
        print(f"log {lg['log']}: clock offset {lg['clock_offset_s'] * 1000:+.1f} ms (heading correlation "
              f"{lg['heading_corr']:.3f}), {lg['telemetry']} samples, {lg['windows']} windows{extra}"
              + (f"; {lg['note']}" if lg["note"] else "")
              + (f"; FLAGGED: {res.flagged[lg['log']]}" if lg["log"] in res.flagged else ""))
    print(f"wrote {args.out}")
    return 0
