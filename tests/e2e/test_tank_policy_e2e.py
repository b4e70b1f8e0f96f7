"""The whole-tank policy (models/tank/, models/README.md) end to end: flashed onto the emulated
board like any blob, its manifest found again by the hash the board reports, and run onboard
by the firmware's own kernel to a target behind the fish, which the default policy never
turns back for (issue 17: 1.34 m off after 10 s)."""

from __future__ import annotations

import json

import pytest

from e2e_support import REPO, run_pdfs

pytestmark = pytest.mark.slow
TANK = REPO / "models" / "tank"


@pytest.fixture
def tank_board(start_emulator, capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))      # the policy registry of this test
    emu = start_emulator("tank", seed=5)
    rc, out, err = run_pdfs(["flash", "--port", emu.port, "--policy", str(TANK / "policy.bin")], capsys)
    assert rc == 0, err
    return emu


def test_tank_policy_turns_back_for_a_target_behind(tank_board, capsys, tmp_path):
    log = tmp_path / "behind.csv"
    rc, out, err = run_pdfs(["trial", "--port", tank_board.port, "--log", str(log), "--target", "-1.0,0.2",
                             "--horizon", "14", "--mode", "onboard", "--json"], capsys)
    assert rc == 0, err
    assert "was trained for" not in err, err                 # inside the whole tank's ranges: no warning
    summary = json.loads(out)
    meta = json.loads(log.with_suffix(".meta.json").read_text())
    manifest = json.loads((TANK / "manifest.json").read_text())
    assert meta["policy_source"] == "flash" and meta["policy_hash"] == manifest["policy"]["hash"]
    assert summary["end_reason"] == "horizon" and summary["lost_frames"] == 0
    # Loose, as the demo's check (4x the success radius): the plant evaluation gives this
    # policy's int8 model the success rate docs/results.md 9 reports for `behind`, and the
    # co-simulation's wall-clock jitter must not fail it; a policy that does not turn ends
    # about 1 m off.
    assert summary["e_pos_m"] < 0.40, summary


def test_tank_policy_warns_past_its_horizons(tank_board, capsys, tmp_path):
    rc, out, err = run_pdfs(["trial", "--port", tank_board.port, "--log", str(tmp_path / "long.csv"),
                             "--target", "0.3,0.3", "--horizon", "2", "--mode", "onboard", "--json"], capsys)
    assert rc == 0, err
    warned = [ln for ln in err.splitlines() if "was trained for" in ln]
    assert len(warned) == 1 and warned[0].startswith("pdfs: warning: the horizon is 2 s (trained: 5-30 s)"), err
