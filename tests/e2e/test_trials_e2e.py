"""End to end against the emulator: flash, a trial in each mode, `trial` and `metrics` agree,
and e_pos / COT recomputed here from the logged samples, then checked against the plant's
ground truth the emulator recorded."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest

from e2e_support import REPO, EmulatorProcess, run_pdfs
from logcheck import EV_ENDED, independent_metrics, rows_of

pytestmark = pytest.mark.slow
POLICY_BIN = REPO / "models" / "policy.bin"
HORIZON = 4.0


def _info(port: str):
    from pdfs_host.device import Device

    with Device.open(port) as dev:
        return dev.connect()


def test_flash_persists_across_emulator_restarts(start_emulator, capsys, tmp_path):
    flash = tmp_path / "board-flash.bin"
    blob = POLICY_BIN.read_bytes()
    emu = start_emulator("first", flash=flash)
    before = _info(emu.port)
    rc, out, err = run_pdfs(["flash", "--port", emu.port, "--policy", str(POLICY_BIN), "--force"], capsys)
    assert rc == 0, err
    after = _info(emu.port)
    assert after.policy_source == 1 and after.policy_hash == blob[24:32]       # now from flash
    assert before.policy_source == 0
    emu.stop()

    emu2 = start_emulator("second", flash=flash)                               # power-cycled board
    again = _info(emu2.port)
    assert again.policy_source == 1 and again.policy_hash == blob[24:32]
    assert again.policy_crc32 == after.policy_crc32
    rc, out, err = run_pdfs(["flash", "--port", emu2.port, "--policy", str(POLICY_BIN)], capsys)
    assert rc == 0 and "already" in (out + err).lower()                        # skipped: same policy

    rc, out, err = run_pdfs(["flash", "--port", emu2.port, "--firmware"], capsys)
    assert rc != 0 and "emulator" in err                                       # refuses, says why


@pytest.fixture(scope="module")
def shared_emulator(tmp_path_factory, firmware_built):
    emu = EmulatorProcess(tmp_path_factory.mktemp("modes"), seed=11)
    yield emu
    emu.stop()


MODES = [
    ("open-loop", ["--gait", "3,25"], ".mcap"),
    ("onboard", [], ".csv"),
    ("host", [], ".csv"),
]


@pytest.mark.parametrize("mode, extra, ext", MODES, ids=[m[0] for m in MODES])
def test_trial_in_each_mode(shared_emulator, mode, extra, ext, capsys, tmp_path):
    emu = shared_emulator
    log = tmp_path / f"{mode}{ext}"
    trials_before = emu.status()["trial"]["started"]     # the previous test waited for its own
    rc, out, err = run_pdfs(["trial", "--port", emu.port, "--log", str(log), "--target", "1.0,0.2",
                             "--horizon", str(HORIZON), "--mode", mode, "--json", *extra], capsys)
    assert rc == 0, err
    # a 4 s horizon is outside what the shipped policy was trained for (5-20 s): one warning line
    # in the policy modes, found by the board's policy hash (onboard) or beside the host policy
    warned = [ln for ln in err.splitlines() if "was trained for" in ln]
    if mode == "open-loop":
        assert warned == []
    else:
        assert len(warned) == 1 and warned[0].startswith("pdfs: warning: the horizon is 4 s (trained: 5-20 s)"), err
    summary = json.loads(out)
    assert summary["end_reason"] == "horizon"
    assert abs(summary["duration_s"] - HORIZON) < 0.02
    assert 0.99 * HORIZON * 100 <= summary["samples"] <= HORIZON * 100 + 1
    assert summary["lost_frames"] == 0 and summary["crc_errors"] == 0 and summary["failsafe_events"] == 0

    # `pdfs metrics` on the same file prints the same summary
    rc, out2, err2 = run_pdfs(["metrics", str(log), "--json"], capsys)
    assert rc == 0, err2
    again = json.loads(out2)
    for key in ("e_pos_m", "cot", "energy_j", "distance_m", "duration_s", "samples", "rate_hz",
                "lost_frames", "crc_errors", "failsafe_events"):
        assert again[key] == summary[key], key

    # recomputed here from the samples
    log_obj_rows = rows_of(log)
    from pdfs_host.trial_log import read_log
    meta = read_log(str(log)).meta
    ox, oy, oyaw = meta["origin_tank"]
    tx, ty = meta["target_trial"]
    target = (ox + tx * math.cos(oyaw) - ty * math.sin(oyaw), oy + tx * math.sin(oyaw) + ty * math.cos(oyaw))
    assert math.dist(target, meta["target_tank"]) < 1e-9                      # trial -> tank frame
    mine = independent_metrics(log_obj_rows, target)
    assert mine["samples"] == summary["samples"]
    assert mine["e_pos_m"] == pytest.approx(summary["e_pos_m"], abs=1e-9)
    assert mine["energy_j"] == pytest.approx(summary["energy_j"], rel=1e-9)
    assert mine["distance_m"] == pytest.approx(summary["distance_m"], abs=1e-9)
    assert mine["cot"] == pytest.approx(summary["cot"], rel=1e-9)

    # ... and against the plant's truth over the same trial (emulator status)
    st = emu.wait_status(lambda st: st["trial"]["started"] == st["trial"]["ended"] == trials_before + 1)
    truth = st["trial_truth"][-1]
    t_end = truth["end"]
    assert t_end is not None and truth["end_reason"] == 0
    e_true = t_end["energy_j"] - truth["start"]["energy_j"]
    assert mine["energy_j"] == pytest.approx(e_true, rel=0.03)               # INA219 model -> firmware -> log
    # the emulated tracker: the logged fix measured closest to the trial's end (tracker time is
    # the emulator's virtual time, the plant's clock) is the true end pose plus 2 mm noise
    speed = math.dist((t_end["x"], t_end["y"]), (truth["start"]["x"], truth["start"]["y"])) / HORIZON
    fixes = [r for r in log_obj_rows if r["kind"] == "fix"]
    near = min(fixes, key=lambda r: abs(r["fix_t"] - t_end["t"]))
    assert abs(near["fix_t"] - t_end["t"]) <= 0.021                           # 50 Hz frames
    assert math.dist((near["x_m"], near["y_m"]), (t_end["x"], t_end["y"])) < 0.01 + 2 * speed * abs(near["fix_t"] - t_end["t"])
    # the host's x_T: fixes and frames are logged in arrival order, and x_T is the last fix that
    # arrived before the end event. The tracker makes it at most 80 ms old at the end: 30 ms
    # latency + a 20 ms frame period + one dropped frame (2 %) + the 5 ms chunk in which the
    # emulator releases a fix or notices the end + 5 ms for the truth's own chunk. A host that
    # reads the pty late (descheduled) has newer fixes before the end event, never older ones
    # (fixes carry their kernel arrival stamps): x_T is then the pose at its own time, within
    # the tracker's noise
    arrivals = [r["host_t"] for r in log_obj_rows if r["kind"] in ("fix", "tel", "cycle", "event", "reply")]
    assert arrivals == sorted(arrivals)
    i_end = next(i for i, r in enumerate(log_obj_rows) if r["kind"] == "event" and r["event"] == EV_ENDED)
    xt_row = [r for r in log_obj_rows[:i_end] if r["kind"] == "fix"][-1]
    assert (xt_row["x_m"], xt_row["y_m"]) == mine["x_T"]
    lag = t_end["t"] - xt_row["fix_t"]
    assert lag <= 0.08, lag
    assert math.dist(mine["x_T"], (t_end["x"], t_end["y"])) < 0.01 + 2 * speed * abs(lag)
    assert mine["distance_m"] > 0.2                                          # it swam

    cycles = [r for r in log_obj_rows if r["kind"] == "cycle"]
    assert len(cycles) >= 5
    decided = [r["decided_by"] for r in cycles]
    expected = {"onboard": 0, "host": 1, "open-loop": 2}[mode]
    # held decisions (stale fix 3, host late 4) may happen, but the mode decides nearly always
    assert sum(d == expected for d in decided) >= len(decided) - 1, decided
    if mode == "open-loop":
        tel = [r for r in log_obj_rows if r["kind"] == "tel" and r["state"] == 1]
        assert tel[-1]["freq_mhz"] == 3000 and abs(tel[-1]["amp_cdeg"] - 2500) <= 5


def test_emulate_help_documents_the_fault_grammar(capsys):
    rc, out, err = run_pdfs(["emulate", "--help"], capsys)
    assert rc == 0
    for word in ("corrupt=R", "drop=R", "stall=T:D", "imu_fail=T", "reset=T", "seconds of trial time",
                 "--realtime", "--port-file", "--flow", "--seed", "--tcp", "--flash", "--baud"):
        assert word in out, word


def test_trial_over_the_tcp_port_finds_its_tracker(start_emulator, capsys, tmp_path):
    emu = start_emulator(extra=("--tcp", "0"))
    url = emu.status()["tcp"]
    assert url.startswith("socket://127.0.0.1:")                               # loopback only
    log = tmp_path / "tcp.csv"
    rc, out, err = run_pdfs(["trial", "--port", url, "--log", str(log), "--target", "0.5",
                             "--horizon", "2", "--mode", "open-loop", "--json"], capsys)
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["end_reason"] == "horizon" and summary["fixes"] > 80 and summary["lost_frames"] == 0


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_emulate_stops_cleanly_on_a_signal(start_emulator, sig):
    import signal as signals

    from pdfs_host import emulator_registry

    emu = start_emulator(faults="corrupt=1e-4")
    assert emu.stdout_first == emu.port                                       # the port path on stdout
    assert emulator_registry.lookup(emu.port)["tracker"].startswith("udp://127.0.0.1:")
    before = emu.wait_status(lambda st: st["virtual_s"] > 0)                  # a periodic write
    emu.proc.send_signal(getattr(signals, sig))
    assert emu.proc.wait(timeout=15) == 0
    err = emu.stderr()
    assert "faults injected: corrupted_bytes_rx=" in err and "stopped at virtual" in err
    assert emulator_registry.lookup(emu.port) is None                         # entry removed
    final = emu.status()                                                      # written at exit
    assert final["pid"] == emu.proc.pid and final["virtual_s"] >= before["virtual_s"] > 0
