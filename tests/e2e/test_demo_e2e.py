"""`pdfs demo`: the README's main job, end to end (short horizon)."""

from __future__ import annotations

import json

import pytest

from e2e_support import REPO, run_pdfs

pytestmark = pytest.mark.slow


def test_demo_flashes_runs_a_trial_and_writes_log_and_plot(tmp_path, capsys, firmware_built, monkeypatch):
    monkeypatch.setenv("PDFS_FW_LIB", str(firmware_built))
    out = tmp_path / "demo"
    rc, stdout, stderr = run_pdfs(["demo", "--out", str(out), "--horizon", "2"], capsys)
    assert rc == 0, stderr
    assert "$ pdfs flash" in stderr and "$ pdfs trial" in stderr and "$ pdfs plot" in stderr
    assert "e_pos" in stdout and "COT" in stdout                          # the trial's summary
    png = (out / "trial.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    meta = json.loads((out / "trial.meta.json").read_text())
    assert meta["complete"] and meta["mode"] == "onboard" and meta["policy_source"] == "flash"
    status = json.loads((out / "emulator.status.json").read_text())
    assert status["trial"]["started"] == 1 and status["trial"]["last_end_reason"] == 0


def test_shipped_policy_reaches_the_demo_target_on_board(tmp_path, capsys, firmware_built, monkeypatch):
    """The whole chain at once: the trained checkpoint, exported to the int8 blob, flashed,
    run by the firmware's own kernel against the plant in the emulator, must swim to the
    demo's target (1.0 m ahead, 10 s). The bound is loose (4x the success radius; the plant
    evaluation gives the int8 policy 0.96 success in still water) so that wall-clock jitter
    in the co-simulation cannot fail it, yet an untrained policy (2.8 m here) cannot pass."""
    monkeypatch.setenv("PDFS_FW_LIB", str(firmware_built))
    manifest = json.loads((REPO / "models" / "manifest.json").read_text())
    if manifest.get("untrained"):
        pytest.skip("models/ ship the untrained placeholder")
    rc, stdout, stderr = run_pdfs(["demo", "--out", str(tmp_path / "demo")], capsys)
    assert rc == 0, stderr
    line = next(ln for ln in stdout.splitlines() if ln.startswith("e_pos"))
    e_pos = float(line.split()[1])
    assert e_pos < 0.40, stdout
