"""Trial logs from an emulator with a hidden plant: the recovery check of `pdfs plant fit`
(tests/plant/test_plant_fit_recovery.py, bench/plant_fit_recovery.py).

Each trial runs against a fresh `pdfs emulate --plant HIDDEN.toml` (its own seed), so that
every log starts with the fish at rest in calm water, as the fitting protocol asks
(docs/plant.md, "Fitting the plant to a fish"); `pdfs trial --log` writes the log.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from pdfs_host.errors import PdfsError


@dataclass(frozen=True)
class Trial:
    name: str
    mode: str               # open-loop or onboard
    target: str             # trial frame X[,Y], m
    horizon_s: float
    gait: str = ""          # open-loop: F,A


# open-loop gaits across f and A, and a turn (the onboard policy to a target off to the left)
PROTOCOL = (
    Trial("gait_3hz_20deg", "open-loop", "1.0", 5.0, "3,20"),
    Trial("gait_1.5hz_30deg", "open-loop", "1.0", 5.0, "1.5,30"),
    Trial("gait_4.5hz_15deg", "open-loop", "1.0", 5.0, "4.5,15"),
    Trial("turn_left", "onboard", "0.8,0.8", 6.0),
)


def _cmd() -> list[str]:
    return [sys.executable, "-m", "pdfs_host.cli"]


def run_trial(trial: Trial, out_dir: Path, plant_file: Path | None, seed: int, flow: str = "",
              ext: str = ".csv", timeout_s: float = 60.0) -> Path:
    """One trial against a fresh emulator; returns the log's path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    port_file = out_dir / f".{trial.name}.port"
    port_file.unlink(missing_ok=True)
    emu_cmd = _cmd() + ["emulate", "--volatile-flash", "--quiet", "--seed", str(seed), "--port-file", str(port_file)]
    if plant_file is not None:
        emu_cmd += ["--plant", str(plant_file)]
    if flow:
        emu_cmd += ["--flow", flow]
    emu = subprocess.Popen(emu_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                           start_new_session=True)
    try:
        deadline = time.monotonic() + timeout_s
        while not port_file.exists():
            if emu.poll() is not None:
                raise PdfsError(f"pdfs emulate exited ({emu.returncode}): {emu.stderr.read().strip()}")
            if time.monotonic() > deadline:
                raise PdfsError("pdfs emulate did not come up")
            time.sleep(0.05)
        port = port_file.read_text().strip()
        log = out_dir / f"{trial.name}{ext}"
        trial_cmd = _cmd() + ["trial", "--port", port, "--log", str(log), "--mode", trial.mode,
                              "--target", trial.target, "--horizon", f"{trial.horizon_s:g}", "--json"]
        if trial.gait:
            trial_cmd += ["--gait", trial.gait]
        done = subprocess.run(trial_cmd, capture_output=True, text=True, timeout=timeout_s)
        if done.returncode != 0:
            raise PdfsError(f"pdfs trial {trial.name} failed ({done.returncode}): {done.stderr.strip()[-400:]}")
        return log
    finally:
        if emu.poll() is None:
            os.killpg(emu.pid, signal.SIGTERM)
            try:
                emu.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(emu.pid, signal.SIGKILL)
                emu.wait()
        port_file.unlink(missing_ok=True)


def run_protocol(out_dir: Path, plant_file: Path | None, trials=PROTOCOL, seed: int = 0, flow: str = "",
                 ext: str = ".csv") -> list[Path]:
    return [run_trial(t, out_dir, plant_file, seed + i, flow, ext) for i, t in enumerate(trials)]
