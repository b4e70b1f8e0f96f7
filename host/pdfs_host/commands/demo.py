"""`pdfs demo`: the whole job once, against the emulator: build, emulate, flash, trial, plot."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import click

from pdfs_host import cli_options as opt
from pdfs_host.console import note
from pdfs_host.errors import PdfsError

DESCRIPTION = """\
Runs the toolchain end to end with no fish: builds the emulator firmware if needed
(`pio run -e emulator`), starts `pdfs emulate` (the firmware's own C code in lockstep with
the simulated fish), flashes the shipped policy (models/policy.bin) with `pdfs flash`,
runs `pdfs trial` to a target ahead of the fish, prints the summary, and writes the log and
`pdfs plot`'s figure into --out. The emulator's flash, log and status stay there too.
"""


@opt.command("demo", help=DESCRIPTION)
@click.option("--out", type=opt.PATH, default=Path("pdfs-demo"), metavar="DIR",
              help="folder for the log, the plot and the emulator's files (default ./pdfs-demo)")
@click.option("--target", default="1.0", metavar="X[,Y]",
              help="target in the trial frame, metres ahead[,left] of the fish (default 1.0)")
@click.option("--horizon", type=float, default=10.0, metavar="T", help="trial duration, s (default 10)")
@click.option("--mode", type=click.Choice(("onboard", "host", "open-loop")), default="onboard",
              help="who decides the gait (default onboard: the board's int8 policy)")
@click.option("--policy", type=opt.PATH, default=None, metavar="FILE",
              help="policy blob to flash (default models/policy.bin of this checkout)")
@opt.seed_option("emulator seed (default 0)")
def command(**params) -> int:
    return run(opt.as_args(params))


def _say(text: str) -> None:
    note(text, who="pdfs demo")


def _flash(port: str, policy: Path) -> None:
    """`pdfs flash --port P --policy FILE --force`, through the library (commands/flash.py)."""
    from pdfs_host.commands.flash import flash_policy
    from pdfs_host.device import Device

    _say(f"$ pdfs flash --port {port} --policy {policy} --force")
    with Device.open(port) as dev:
        info = dev.connect()
        res = flash_policy(dev, info, policy.read_bytes(), source=str(policy), force=True)
    print(f"flashed policy {res.policy_hash} ({res.size} bytes, crc32 {res.crc32:08x}) to {port} "
          f"in {res.seconds:.1f} s: verified")


def _trial(port: str, log: Path, target: str, horizon: float, mode: str) -> bool:
    """`pdfs trial ...`, through the library (pdfs_host.trial_session); True if it completed."""
    from pdfs_host.metrics import format_summary
    from pdfs_host.trial_session import MODES, TrialArgs, parse_target, resolve_tracker, trial

    _say(f"$ pdfs trial --port {port} --log {log} --target {target} --horizon {horizon:g} --mode {mode}")
    ta = TrialArgs(port=port, log=str(log), target=parse_target(target), horizon_s=horizon, mode=MODES[mode],
                   gait=(3.0, 20.0), tracker=None, json=False)
    result = trial(ta, resolve_tracker(port, None))
    if result.summary is not None:
        print(f"log              {log}")
        print(format_summary(result.summary))
        sys.stdout.flush()
    if result.outcome.failure or result.outcome.interrupted or result.summary is None:
        why = result.outcome.failure or ("interrupted" if result.outcome.interrupted else str(result.log_error))
        note(f"error: the trial did not complete: {why}")
        return False
    return True


def _plot(log: Path, png: Path) -> bool:
    """`pdfs plot LOG -o PNG`, through the library (pdfs_host.plotting)."""
    _say(f"$ pdfs plot {log} -o {png}")
    try:
        from pdfs_host.plotting import plot_log
    except ImportError as exc:
        _say(f"no plot: {exc} (pip install matplotlib)")
        return False
    from pdfs_host.trial_log import read_log

    print(plot_log(read_log(log), png))
    return True


def run(args) -> int:
    from pdfs_host.emulator import firmware_lib

    root = firmware_lib.repo_root()
    policy = args.policy or root / "models" / "policy.bin"
    if not policy.is_file():
        raise PdfsError(f"no policy blob at {policy}", hint="run `pdfs export` or pass --policy FILE")
    out = args.out
    out.mkdir(parents=True, exist_ok=True)

    _say("building the emulator firmware if needed (pio run -e emulator)")
    lib = firmware_lib.locate_library(quiet=False)
    _say(f"firmware library {lib}")

    port_file, status, emu_log = out / "emulator.port", out / "emulator.status.json", out / "emulator.log"
    log, png = out / "trial.csv", out / "trial.png"
    for stale in (port_file,):
        stale.unlink(missing_ok=True)
    env = dict(os.environ, PDFS_FW_LIB=str(lib))
    cmd = [sys.executable, "-m", "pdfs_host", "emulate", "--port-file", str(port_file), "--status", str(status),
           "--flash", str(out / "emulator-flash.bin"), "--seed", str(args.seed)]
    _say("starting the emulator: pdfs " + " ".join(cmd[3:]))
    with open(emu_log, "w") as emu_err:
        emu = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=emu_err, env=env)
    failed: list[str] = []
    try:
        deadline = time.monotonic() + 120
        while not port_file.exists():
            if emu.poll() is not None:
                tail = "\n".join(emu_log.read_text().strip().splitlines()[-5:])
                raise PdfsError(f"the emulator exited ({emu.returncode}) before it was ready:\n{tail}",
                                hint=f"see {emu_log}")
            if time.monotonic() > deadline:
                raise PdfsError("the emulator did not start within 120 s", hint=f"see {emu_log}")
            time.sleep(0.05)
        port = port_file.read_text().strip()
        _say(f"emulator ready on {port}")

        # --force: upload even when the compiled-in policy is the same blob, so the demo shows
        # the upload, the board-side validation and the verification
        try:
            _flash(port, policy)
        except PdfsError as exc:
            raise PdfsError(f"flashing the policy failed: {exc.message}; the demo stops here",
                            hint=exc.hint or f"the emulator's log: {emu_log}") from None
        try:
            if not _trial(port, log, args.target, args.horizon, args.mode):
                failed.append("trial")
        except PdfsError as exc:
            note(exc.render(), who=None)
            failed.append("trial")
    finally:
        if emu.poll() is None:
            emu.send_signal(signal.SIGTERM)
            try:
                emu.wait(timeout=15)
            except subprocess.TimeoutExpired:
                emu.kill()
                emu.wait()
    if log.exists() and not _plot(log, png):
        failed.append("plot")
    _say(f"files in {out}/: " + ", ".join(p.name for p in sorted(out.iterdir()) if p.is_file()))
    if failed:
        _say("incomplete: " + ", ".join(f"`pdfs {n}`" for n in failed) + " did not succeed (see above)")
        return 1
    _say(f"done: log {log}, plot {png}")
    return 0
