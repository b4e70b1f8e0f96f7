"""The firmware fuzz targets build and run (scripts/fuzz_firmware.sh, docs/firmware.md Fuzzing).

A smoke test, not the campaign: every seed of fuzz_commands runs once from the boot snapshot
and once from a real power-on (PDFS_FUZZ_CHECK_BOOT=1: the harness aborts unless both give
the same board output and state); the seeds must reach the trial states and the upload
outcomes they are written for (the harness's reach summary); then both targets fuzz for a
few seconds with no finding."""

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "fuzz_firmware.sh"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("clang") is None, reason="clang not installed (apt-get install clang)"),
]


def _reach(log: str) -> dict[str, list[int]]:
    """the reach summary fuzz_commands prints at exit: row name -> numbers"""
    rows = {}
    start = log.index("fuzz_commands reach:")
    for line in log[start:].splitlines()[1:]:
        m = re.match(r"^  ([A-Za-z_ ]+?)\s+((?:\d+\s*)+)$", line)
        if m:
            rows[m.group(1).strip()] = [int(v) for v in m.group(2).split()]
    return rows


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    env = dict(os.environ, FUZZ_DIR=str(d))
    subprocess.run(["bash", str(SCRIPT), "--build"], cwd=ROOT, env=env, check=True, timeout=600)
    subprocess.run([str(ROOT / ".venv/bin/python") if (ROOT / ".venv/bin/python").exists() else "python3",
                    str(ROOT / "scripts/fuzz_seeds.py"), str(d / "seeds")], cwd=ROOT, check=True)
    return d


def test_seeds_match_a_real_boot_and_reach_trials_and_uploads(fuzz_dir):
    seeds = fuzz_dir / "seeds" / "fuzz_commands"
    run = subprocess.run([str(fuzz_dir / "bin" / "fuzz_commands"), "-runs=0", str(seeds)],
                         cwd=fuzz_dir, env=dict(os.environ, PDFS_FUZZ_CHECK_BOOT="1"),
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    reach = _reach(run.stderr)
    n_seeds = len(list(seeds.iterdir()))
    for command in ("START_TRIAL", "STOP", "SET_ACTION", "POLICY_BEGIN", "POLICY_CHUNK", "POLICY_COMMIT",
                    "POLICY_REVERT", "REBOOT", "HELLO"):
        assert reach[command][0] > 0, f"no seed got {command} answered"
    assert reach["POLICY_CHUNK"][1] > 0 and reach["POLICY_COMMIT"][1] > 0  # E_OFFSET, a failed commit
    idle, trial, ramp_down, fault = reach["state"]
    assert trial > 0 and ramp_down > 0 and fault > 0 and idle > 0
    assert all(n > 0 for n in reach["trial mode"]), "open-loop, host and onboard trials"
    horizon, stop, host_timeout = reach["trial end"][:3]
    assert horizon > 0 and stop > 0 and host_timeout > 0
    m = re.search(r"flash policy active (\d+), RX overflow (\d+)", run.stderr)
    assert m and int(m.group(1)) > 0 and int(m.group(2)) > 0
    assert re.search(rf"of {n_seeds + 1} inputs", run.stderr)  # libFuzzer runs an empty input too


def test_regressions_run_clean(fuzz_dir):
    """firmware/fuzz/regressions/: inputs the campaigns found, each run from the boot snapshot
    and from a real power-on. torn-head-passes-crc: a reset cuts a TELEMETRY frame on a COBS
    block boundary where its last two bytes are the CRC-16 of the rest, so the torn head decodes
    as a 1-byte TELEMETRY (found by bench/fuzz_speed.sh, 2026-12-18); the harness once took it
    for a frame the board sent and aborted."""
    regressions = ROOT / "firmware" / "fuzz" / "regressions"
    run = subprocess.run([str(fuzz_dir / "bin" / "fuzz_commands"), "-runs=0", str(regressions)],
                         cwd=fuzz_dir, env=dict(os.environ, PDFS_FUZZ_CHECK_BOOT="1"),
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    m = re.search(r"torn frames passing the CRC (\d+)", run.stderr)
    assert m and int(m.group(1)) >= 1, run.stderr[-3000:]


def test_both_targets_fuzz_briefly_without_finding(fuzz_dir):
    env = dict(os.environ, FUZZ_DIR=str(fuzz_dir))
    run = subprocess.run(["bash", str(SCRIPT), "5"], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    for target in ("fuzz_frame", "fuzz_commands"):
        m = re.search(rf"^{target}: (\d+) inputs run, .* findings: 0 \(exit 0", run.stdout, re.M)
        assert m and int(m.group(1)) > 0, run.stdout
