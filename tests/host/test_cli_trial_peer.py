"""`pdfs trial` / `pdfs metrics` / `pdfs plot` end to end against the protocol test peer
on a pty (the emulator's own tests live in tests/e2e/)."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


from host_support import CliPdfs, make_host_policy_onnx, telemetry_rows
from pdfs_host.metrics import MASS_KG, G
from pdfs_host.protocol import messages as m
from pdfs_host.trial_log import read_log

pdfs = CliPdfs()   # `pdfs ARGV` in this process (click CliRunner)

ROOT = Path(__file__).resolve().parents[2]


def run_trial(peer, log, *extra):
    rc = pdfs(["trial", "--port", peer.port, "--log", str(log), "--target", "0.4,0.1", "--horizon", "3",
               "--json", *extra])
    out, err = pdfs.readouterr()
    return rc, out, err


@pytest.mark.parametrize("ext", ["csv", "mcap"])
def test_onboard_trial_logs_and_metrics_agree(make_peer, tmp_path, ext):
    peer = make_peer(speed=5.0)
    log = tmp_path / f"trial.{ext}"
    rc, out, err = run_trial(peer, log)
    assert rc == 0, err
    summary = json.loads(out)
    for key in ("e_pos_m", "cot", "energy_j", "distance_m", "duration_s", "samples", "rate_hz", "lost_frames",
                "crc_errors", "failsafe_events"):
        assert key in summary
    assert summary["end_reason"] == "horizon" and summary["complete"]
    assert summary["samples"] >= 295 and 95 <= summary["rate_hz"] <= 105
    assert summary["lost_frames"] == 0 and summary["crc_errors"] == 0

    # pdfs metrics gives the identical document
    assert pdfs(["metrics", str(log), "--json"]) == 0
    again = json.loads(pdfs.readouterr().out)
    summary.pop("log"), again.pop("log")
    assert again == summary

    # recompute e_pos and COT independently from the logged rows
    lg = read_log(log)
    rows = lg.rows
    start = next(i for i, r in enumerate(rows) if r["kind"] == "event" and r["event"] == 1)
    end = next(i for i, r in enumerate(rows) if r["kind"] == "event" and r["event"] == 2)
    fixes_before = [r for r in rows[:start] if r["kind"] == "fix"]
    fixes_in = [r for r in rows[start:end] if r["kind"] == "fix"]
    x0, xt = fixes_before[-1], fixes_in[-1]
    # the target: 0.4 ahead, 0.1 left of the origin pose, in the tank frame
    ox, oy, oyaw = lg.meta["origin_tank"]
    tx = ox + 0.4 * math.cos(oyaw) - 0.1 * math.sin(oyaw)
    ty = oy + 0.4 * math.sin(oyaw) + 0.1 * math.cos(oyaw)
    assert summary["e_pos_m"] == pytest.approx(math.hypot(xt["x_m"] - tx, xt["y_m"] - ty), rel=1e-9)
    t0, t1 = rows[start]["board_t"], rows[end]["board_t"]
    tel = [r for r in rows[start:end] if r["kind"] == "tel" and t0 <= r["board_t"] <= t1]
    e = sum((tel[i]["board_t"] - tel[i - 1]["board_t"]) * (tel[i]["power_mw"] + tel[i - 1]["power_mw"]) / 2000
            for i in range(1, len(tel)))
    d = math.hypot(xt["x_m"] - x0["x_m"], xt["y_m"] - x0["y_m"])
    assert summary["energy_j"] == pytest.approx(e, rel=1e-9)
    assert summary["cot"] == pytest.approx(e / (MASS_KG * G * d), rel=1e-9)
    # fixes and the board's frames are logged in the order they arrived (host_t is each one's
    # arrival stamp), so x_T is the last fix that arrived before the end event
    arrivals = [r["host_t"] for r in rows if r["kind"] in ("fix", "tel", "cycle", "event", "reply")]
    assert arrivals == sorted(arrivals)
    assert all(r["host_t"] <= rows[end]["host_t"] for r in fixes_in)
    assert all(r["host_t"] >= rows[end]["host_t"] for r in rows[end:] if r["kind"] == "fix")

    # the board saw the fixes relayed (>= 20 Hz of board time) and a tank-frame target
    fixes = [x for x in peer.log.received if isinstance(x, m.PosFix)]
    assert len(fixes) >= 20 * 3
    start_msg = next(x for x in peer.log.received if isinstance(x, m.StartTrial))
    assert (start_msg.target_x_mm, start_msg.target_y_mm) == (round(tx * 1000), round(ty * 1000))
    assert start_msg.mode == 2 and start_msg.horizon_ms == 3000
    assert lg.meta["build_id"] == "testpeer-sim" and lg.meta["policy_hash"] == "00" * 8

    # and plot draws it
    png = tmp_path / "trial.png"
    assert pdfs(["plot", str(log), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_trial_over_a_socket_url(make_peer, tmp_path):
    peer = make_peer(transport="tcp", speed=5.0)
    rc, out, err = run_trial(peer, tmp_path / "s.csv")
    assert rc == 0, err
    s = json.loads(out)
    assert s["end_reason"] == "horizon" and s["samples"] >= 295 and s["lost_frames"] == 0


def test_open_loop_sends_the_gait(make_peer, tmp_path):
    peer = make_peer(speed=5.0)
    rc, out, err = run_trial(peer, tmp_path / "o.csv", "--mode", "open-loop", "--gait", "2.5,25")
    assert rc == 0, err
    st = next(x for x in peer.log.received if isinstance(x, m.StartTrial))
    assert (st.mode, st.freq_mhz, st.amp_cdeg, st.bias_cdeg) == (0, 2500, 2500, 0)
    assert json.loads(out)["mode"] == "open-loop"


def test_host_mode_runs_the_onnx_policy(make_peer, tmp_path, monkeypatch):
    onnx_path = make_host_policy_onnx(tmp_path / "policy.onnx")
    monkeypatch.setenv("PDFS_HOST_POLICY", str(onnx_path))
    peer = make_peer(speed=5.0)
    rc, out, err = run_trial(peer, tmp_path / "h.csv", "--mode", "host")
    assert rc == 0, err
    from pdfs_host.host_policy import HostPolicy

    pol = HostPolicy(onnx_path)
    acts = [x for x in peer.log.received if isinstance(x, m.SetAction)]
    cycles = [r for r in read_log(tmp_path / "h.csv").rows if r["kind"] == "cycle"]
    assert len(acts) >= 3 and len(acts) >= len(cycles) - 1
    obs = [cycles[0][f"obs_{n}"] for n in ("tgt_fwd", "tgt_lat", "u_cyc", "v_cyc", "r_cyc", "t_left", "p_cyc",
                                           "a_prev0", "a_prev1", "a_prev2", "t_cyc", "fix_age")]
    expect = tuple(int(round(float(v) * 10000)) for v in pol.act(obs))
    assert acts[0].action == expect
    assert read_log(tmp_path / "h.csv").meta["host_policy"]["sha256"] == pol.sha256


def test_tracker_is_found_for_a_registered_port_and_otherwise_named(make_peer, tmp_path):
    peer = make_peer(speed=5.0, register=False)
    rc = pdfs(["trial", "--port", peer.port, "--log", str(tmp_path / "x.csv"), "--target", "1", "--horizon", "2"])
    err = pdfs.readouterr().err
    assert rc == 1 and err.count("\n") == 1 and "--tracker" in err
    rc = pdfs(["trial", "--port", peer.port, "--log", str(tmp_path / "x.csv"), "--target", "1", "--horizon", "2",
               "--tracker", peer.tracker_url, "--json"])
    assert rc == 0 and json.loads(pdfs.readouterr().out)["end_reason"] == "horizon"


def test_corrupted_frames_are_counted_and_never_logged(make_peer, tmp_path):
    peer = make_peer(speed=5.0, corrupt_rate=1e-3, seed=11)
    log = tmp_path / "c.csv"
    rc, out, err = run_trial(peer, log)
    assert rc == 0, err
    s = json.loads(out)
    assert s["crc_errors"] + s["framing_errors"] > 0
    assert s["lost_frames"] >= s["telemetry_lost"] > 0
    rows = read_log(log).of_kind("tel")
    bad = peer.log.corrupted_tel_seqs
    assert not bad & {r["tel_seq"] for r in rows}
    assert all(r["accel_z"] == 16384 and r["bus_mv"] == 7400 for r in rows)


@pytest.mark.parametrize("end_field, reason", [(True, "horizon"), (False, "end_event_lost")])
def test_lost_start_and_end_events_do_not_hang_the_trial(make_peer, tmp_path, end_field, reason):
    """The TRIAL_ENDED frame lost: the flags' END field says how the trial ended (a board
    without it: the reason is unknown, and said so)."""
    peer = make_peer(speed=5.0, drop_events=(1, 2), end_field=end_field)
    log = tmp_path / "e.csv"
    rc, out, err = run_trial(peer, log)
    assert rc == 0, err
    s = json.loads(out)
    assert s["end_reason"] == reason and s["end_event_lost"]
    assert s["duration_s"] == pytest.approx(3.0, abs=0.05) and 295 <= s["samples"] <= 305
    assert pdfs(["metrics", str(log), "--json"]) == 0
    again = json.loads(pdfs.readouterr().out)
    assert again["energy_j"] == s["energy_j"] and again["samples"] == s["samples"]


def test_no_tracker_fix_is_one_clear_error(make_peer, tmp_path):
    peer = make_peer(speed=5.0, register=False)
    rc = pdfs(["trial", "--port", peer.port, "--log", str(tmp_path / "n.csv"), "--target", "1", "--horizon", "2",
               "--tracker", "udp://127.0.0.1:0"])   # nothing sends there
    err = pdfs.readouterr().err
    assert rc == 1 and "no tracker fix arrived" in err.strip().splitlines()[-1]
    assert read_log(tmp_path / "n.csv").of_kind("tel")   # what arrived is logged
    assert not any(isinstance(x, m.StartTrial) for x in peer.log.received)


def test_sensor_fault_ends_with_a_clear_report(make_peer, tmp_path):
    peer = make_peer(speed=5.0, sensor_fault_at=2.0)
    rc = pdfs(["trial", "--port", peer.port, "--log", str(tmp_path / "s.csv"), "--target", "1", "--horizon", "10",
               "--json"])
    out, err = pdfs.readouterr()
    assert rc == 3
    last = err.strip().splitlines()[-1]
    assert "IMU" in last and last.startswith("pdfs: error:")
    s = json.loads(out)
    assert s["end_reason"] == "imu_fault" and s["failsafe_breakdown"] == {"SENSOR_FAULT": 1}


def test_board_reset_mid_trial_is_reported_and_the_log_is_intact(make_peer, tmp_path):
    peer = make_peer(speed=5.0, reset_at=2.0)
    log = tmp_path / "r.csv"
    rc = pdfs(["trial", "--port", peer.port, "--log", str(log), "--target", "1", "--horizon", "10", "--json"])
    out, err = pdfs.readouterr()
    assert rc == 3 and "reset" in err and "watchdog" in err
    s = json.loads(out)
    assert s["end_reason"] == "board_reset" and s["resets"] == 1
    rows = read_log(log).rows
    boot = next(i for i, r in enumerate(rows) if r["kind"] == "event" and r["event"] == 7)
    before = [r["tel_seq"] for r in rows[:boot] if r["kind"] == "tel"]
    assert len(before) > 100 and before == list(range(before[0], before[0] + len(before)))   # intact
    assert s["samples"] >= 50 and s["rate_hz"] > 95   # the trial up to the reset (at board time 2 s)


def test_reset_whose_boot_frame_was_lost_is_still_detected(make_peer, tmp_path):
    peer = make_peer(speed=5.0, reset_at=2.0, drop_events=(7,))
    log = tmp_path / "r2.csv"
    rc = pdfs(["trial", "--port", peer.port, "--log", str(log), "--target", "1", "--horizon", "10", "--json"])
    out, err = pdfs.readouterr()
    last = err.strip().splitlines()[-1]
    assert rc == 3 and "reset" in last and "watchdog" in last   # the reason, from INFO
    s = json.loads(out)
    assert s["end_reason"] == "board_reset" and s["resets"] == 1 and s["lost_frames"] == 0
    assert s["failsafe_breakdown"] == {"BOOT": 1}


def test_silent_board_is_detected(make_peer, tmp_path):
    peer = make_peer(speed=4.0, silent_at=1.5)
    rc = pdfs(["trial", "--port", peer.port, "--log", str(tmp_path / "q.csv"), "--target", "1", "--horizon", "20"])
    out, err = pdfs.readouterr()
    assert rc == 3 and "went silent" in err
    assert "samples" in out    # the summary of what was logged is still printed


def _spawn_trial(peer, log, horizon="30", sigint=None):
    """`pdfs trial` in a process of its own; sigint: the SIGINT disposition it starts with
    (None: this process's)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "core"), str(ROOT / "host")]))
    return subprocess.Popen([sys.executable, "-m", "pdfs_host", "trial", "--port", peer.port, "--log", str(log),
                             "--target", "1", "--horizon", horizon, "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True,
                            preexec_fn=None if sigint is None else lambda: signal.signal(signal.SIGINT, sigint))


def _wait_rows(log, n, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and sum(1 for _ in open(log)) > n:
            return
        time.sleep(0.05)
    raise AssertionError("the trial did not start logging")


@pytest.mark.parametrize("sigint", [signal.SIG_DFL, signal.SIG_IGN], ids=["terminal", "started_ignoring_sigint"])
def test_ctrl_c_stops_the_fish_and_leaves_a_readable_log(make_peer, tmp_path, sigint):
    """Ctrl-C stops the fish: also when the process started with SIGINT ignored, as a script's
    `pdfs trial ... &` does (it once swam on to the horizon and exited 0)."""
    peer = make_peer(speed=2.0)
    log = tmp_path / "i.csv"
    p = _spawn_trial(peer, log, sigint=sigint)
    _wait_rows(log, 300)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=20)
    assert p.returncode == 130, err
    assert "stopped" in err
    assert any(isinstance(x, m.Stop) for x in peer.log.received)
    s = json.loads(out)
    assert s["end_reason"] == "stop_command" and s["complete"] and s["samples"] > 50


def test_killed_host_leaves_a_readable_log(make_peer, tmp_path):
    peer = make_peer(speed=2.0)
    log = tmp_path / "k.mcap"
    p = _spawn_trial(peer, log)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and telemetry_rows(log) < 300:
        time.sleep(0.1)
    p.kill()
    p.communicate(timeout=10)
    lg = read_log(log)
    assert lg.truncated and lg.meta["build_id"] == "testpeer-sim"
    tel = lg.of_kind("tel")
    assert len(tel) >= 300
    seqs = [r["tel_seq"] for r in tel]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert pdfs(["metrics", str(log)]) == 0   # the summary of an incomplete log


def test_the_shipped_onnx_policy_loads_and_acts(repo_root, monkeypatch):
    from pdfs_host.host_policy import HostPolicy

    monkeypatch.delenv("PDFS_HOST_POLICY", raising=False)
    if not (repo_root / "models" / "policy.onnx").exists():
        pytest.skip("models/policy.onnx not exported yet")
    pol = HostPolicy()
    assert pol.spec_id == "obs_v1" and pol.dims == (12, 64, 64, 3)
    pol.check_board("obs_v1", (12, 64, 64, 3))
    a = pol.act([0.5, 0.1, 0.2, 0.0, 0.1, 10.0, 3.0, 0.0, 0.0, 0.0, 0.33, 0.05])
    assert a.shape == (3,) and all(-1 <= v <= 1 for v in a)
    assert (pol.act([0.5] * 12) == pol.act([0.5] * 12)).all()
