"""Fault tests end to end: the emulator injects, the real host and firmware cope, and the
test checks what each reports against what the emulator says it injected."""

from __future__ import annotations

import json
import signal
import time

import pytest
from pdfs_host.protocol import FrameDecoder

from e2e_support import pdfs_subprocess, run_pdfs
from logcheck import EV_BOOT, EV_ENDED, EV_STARTED, board_telemetry, row_matches, rows_of

pytestmark = pytest.mark.slow


def _trial(port, log, horizon, capsys, *extra):
    rc, out, err = run_pdfs(["trial", "--port", port, "--log", str(log), "--target", "1.0", "--horizon",
                             str(horizon), "--mode", "open-loop", "--json", *extra], capsys)
    return rc, (json.loads(out) if out.strip() else None), err


def _reset_index(rows, start):
    """The row where the board's reset shows: its BOOT event, or (that frame lost) the first
    telemetry row whose tel_seq went back."""
    last = None
    for i in range(start, len(rows)):
        r = rows[i]
        if r["kind"] == "event" and r["event"] == EV_BOOT:
            return i
        if r["kind"] == "tel":
            if last is not None and r["tel_seq"] < last:
                return i
            last = r["tel_seq"]
    raise AssertionError("no reset in the log")


def _done(st):
    return st["trial"]["started"] >= 1 and st["trial"]["ended"] == st["trial"]["started"]


def test_corruption_every_damaged_frame_is_counted_and_none_is_logged(start_emulator, capsys, tmp_path):
    # corruption at 1e-3 per byte, both directions, for 4 s inside a 5 s trial: the whole
    # window is seen by the host's session (opened before, closed after)
    emu = start_emulator(faults="corrupt=1e-3@0.5:4", seed=5)
    log = tmp_path / "corrupt.csv"
    rc, summary, err = _trial(emu.port, log, 5, capsys)
    assert rc == 0, err
    st = emu.wait_status(_done)
    injected = st["faults"]
    assert injected["corrupted_bytes_tx"] > 10 and injected["damaged_frames_tx"] > 10

    rows = rows_of(log)
    links = [r for r in rows if r["kind"] == "link"]
    seen = ((links[-1]["crc_errors"] + links[-1]["framing_errors"])
            - (links[0]["crc_errors"] + links[0]["framing_errors"]))         # during the log only
    assert seen == injected["damaged_frames_tx"]                           # every one counted
    assert summary["corrupted_frames"] >= injected["damaged_frames_tx"]
    assert summary["telemetry_lost"] > 0 or summary["lost_frames"] > 0

    # no corrupt row: every logged telemetry row is, field for field, a frame the board sent
    emu.stop()                                      # flushes and closes the TX capture
    sent = board_telemetry(emu.capture)
    tel_rows = [r for r in rows if r["kind"] == "tel"]
    assert len(tel_rows) > 400
    for r in tel_rows:
        assert any(row_matches(r, t) for t in sent[r["tel_seq"]]), r


def test_silent_host_failsafe_brings_the_gait_to_rest(start_emulator, tmp_path):
    """A host that starts a trial, relays fixes, then goes silent (the process is alive and
    still reading): the firmware's host-timeout failsafe ramps the gait to rest within
    1.5 s of the last host frame, measured in virtual time from the telemetry."""
    from pdfs_host import emulator_registry
    from pdfs_host.device import Device
    from pdfs_host.protocol import EventCode, Mode, PosFix, StartTrial, Telemetry, Event
    from pdfs_host.tracker import TrackerStream

    emu = start_emulator()
    tel: list[tuple[float, Telemetry]] = []
    events: list[tuple[float, Event]] = []

    def listen(msg, seq, host_t):
        if isinstance(msg, Telemetry):
            tel.append((host_t, msg))
        elif isinstance(msg, Event):
            events.append((host_t, msg))

    url = emulator_registry.lookup(emu.port)["tracker"]
    with Device.open(emu.port) as dev, TrackerStream(url) as tracker:
        dev.add_listener(listen)
        dev.connect()
        fix = None
        while fix is None:
            fixes = tracker.read(0.5)
            fix = fixes[-1] if fixes else None
        dev.request(StartTrial(mode=Mode.OPEN_LOOP, flags=0, target_x_mm=round(fix.x * 1000) + 1000,
                               target_y_mm=round(fix.y * 1000), horizon_ms=30000, freq_mhz=3000,
                               amp_cdeg=2500, bias_cdeg=0))
        t_start = None
        while True:                                     # relay fixes for 2 s of board time
            for f in tracker.read(0.02):
                dev.send(PosFix(x_0p1mm=round(f.x * 1e4), y_0p1mm=round(f.y * 1e4),
                                yaw_1e4rad=round(f.yaw * 1e4), age_ms=0))
            if tel:
                t_start = tel[0][1].t_us if t_start is None else t_start
                if tel[-1][1].t_us - t_start > 2_000_000:
                    break
        silent_since_wall = time.monotonic()          # from here on the host only listens
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if any(e.code == EventCode.TRIAL_ENDED for _, e in events):
                time.sleep(1.0)                       # a little more telemetry after the end
                break
            time.sleep(0.05)
        last_host_v = emu.wait_status(lambda st: st["link"]["last_host_rx_virtual_s"] is not None
                                      and st["trial"]["ended"] >= 1)["link"]["last_host_rx_virtual_s"]

    timeout_ev = [(w, e) for w, e in events if e.code == EventCode.HOST_TIMEOUT]
    ended = [e for _, e in events if e.code == EventCode.TRIAL_ENDED]
    assert timeout_ev and ended and ended[0].value == 2               # reason 2: host timeout
    # the board's clock and the emulator's virtual clock differ by the boot offset
    boot_offset_s = emu.status()["trial_truth"][-1]["start"]["t"] - next(
        e.t_us for _, e in events if e.code == EventCode.TRIAL_STARTED) * 1e-6
    t_timeout = timeout_ev[0][1].t_us * 1e-6 + boot_offset_s
    assert 1.0 <= t_timeout - last_host_v <= 1.05                      # host_timeout_ms = 1000
    at_rest = [m for _, m in tel if m.t_us * 1e-6 + boot_offset_s > t_timeout and m.amp_cdeg <= 50
               and max(abs(s) for s in m.setpoint_cdeg) <= 100]
    assert at_rest, "the gait never came to rest"
    rest_v = at_rest[0].t_us * 1e-6 + boot_offset_s
    assert rest_v - last_host_v <= 1.5
    # co-simulation: the silence the firmware measured was a real one (>= timeout - lookahead)
    assert timeout_ev[0][0] - silent_since_wall >= 1.0 - 0.25 - 0.05


def test_sensor_failure_ends_the_trial_with_a_clear_report(start_emulator, capsys, tmp_path):
    emu = start_emulator(faults="imu_fail=1.5")
    log = tmp_path / "imu.csv"
    rc, summary, err = _trial(emu.port, log, 5, capsys)
    assert rc == 3                                                      # trial aborted
    assert "IMU (MPU-6050) stopped answering" in err
    assert summary["end_reason"] == "imu_fault" and summary["failsafe_events"] >= 1
    assert 1.45 <= summary["duration_s"] <= 1.7
    rows = rows_of(log)
    assert any(r["kind"] == "event" and r["event"] == 6 and r["value"] == 0 for r in rows)   # SENSOR_FAULT imu
    st = emu.wait_status(_done)
    assert st["faults"]["device_faults"] == 1
    # the next trial is refused while the sensor is dead, with a clear message
    rc, _, err = _trial(emu.port, tmp_path / "again.csv", 2, capsys)
    assert rc != 0 and "sensor" in err.lower()


def test_board_reset_mid_trial_is_reported_and_the_log_is_intact(start_emulator, capsys, tmp_path):
    emu = start_emulator(faults="reset=2")
    log = tmp_path / "reset.csv"
    rc, summary, err = _trial(emu.port, log, 5, capsys)
    assert rc == 3
    # the reason (3, external pin) comes with the BOOT event: the board sends a lone 0x00
    # before it after every boot (protocol.md, Framing), so a frame the reset cut off ends
    # there and cannot swallow the BOOT frame
    assert "the board reset during the trial (reset reason external_pin)" in err
    assert "BOOT event was lost" not in err and "BOOT frame was lost" not in err
    assert summary["end_reason"] == "board_reset" and summary["resets"] == 1
    assert summary["failsafe_breakdown"] == {"BOOT": 1}
    rows = rows_of(log)
    i_start = next(i for i, r in enumerate(rows) if r["kind"] == "event" and r["event"] == EV_STARTED)
    i_boot = _reset_index(rows, i_start)
    assert rows[i_boot]["kind"] == "event" and rows[i_boot]["value"] == 3   # BOOT, external pin
    assert not any(r["kind"] == "host" and "reset reason from INFO" in r["note"] for r in rows)
    tel = [r for r in rows[i_start:i_boot] if r["kind"] == "tel"]
    seqs = [r["tel_seq"] for r in tel]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))            # nothing missing up to the reset
    assert 1.9 <= (tel[-1]["t_us"] - tel[0]["t_us"]) * 1e-6 <= 2.05
    st = emu.wait_status(lambda s: s["faults"]["resets"] == 1 and s["resets"]["external pin"] == 1)
    assert st["boots_seen"] >= 2
    # a frame in flight at the reset (if there was one) is the only damage: the board's own
    # stream holds it as at most one undecodable piece, and the host counted exactly that
    dec = FrameDecoder()
    dec.feed(emu.capture.read_bytes())
    torn = dec.crc_errors + dec.framing_errors
    assert torn <= 1
    assert summary["corrupted_frames"] == torn and summary["lost_frames"] == 0
    # the same file again through `pdfs metrics`
    rc, out, err = run_pdfs(["metrics", str(log), "--json"], capsys)
    assert rc == 0 and json.loads(out)["resets"] == 1


def test_killing_the_host_mid_trial_leaves_a_readable_log_and_the_fish_stops(start_emulator, capsys, tmp_path):
    emu = start_emulator()
    log = tmp_path / "killed.csv"
    host = pdfs_subprocess(["trial", "--port", emu.port, "--log", str(log), "--target", "1.0",
                            "--horizon", "30", "--mode", "open-loop"])
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if log.exists() and log.read_text().count("\n") > 200 and emu.status()["trial"]["running"]:
                break
            time.sleep(0.1)
        host.send_signal(signal.SIGKILL)
        host.wait(timeout=10)
    finally:
        if host.poll() is None:
            host.kill()
    rows = rows_of(log)
    assert sum(r["kind"] == "tel" for r in rows) > 100
    rc, out, err = run_pdfs(["metrics", str(log), "--json"], capsys)
    assert rc == 0, err
    m = json.loads(out)
    assert m["samples"] > 100 and m["end_reason"] in ("incomplete", "truncated", "log_ended")
    # the firmware noticed the silence and ended the trial (reason 2, host timeout)
    st = emu.wait_status(lambda s: s["trial"]["ended"] >= 1, timeout=20)
    assert st["trial_truth"][-1]["end_reason"] == 2


def test_link_stall_loses_frames_the_host_counts(start_emulator, capsys, tmp_path):
    emu = start_emulator(faults="stall=1:0.5")
    log = tmp_path / "stall.csv"
    rc, summary, err = _trial(emu.port, log, 3, capsys)
    assert rc == 0, err
    st = emu.wait_status(_done)
    lost_bytes = st["faults"]["stall_lost_bytes_tx"]
    assert 0.45 * 5500 <= lost_bytes <= 0.55 * 5800
    # 0.5 s of a 100 Hz stream: about 50 telemetry frames gone, each of them counted
    assert 45 <= summary["telemetry_lost"] <= 52
    assert summary["end_reason"] == "horizon"


def test_flash_and_trial_succeed_through_a_noisy_link(start_emulator, capsys, tmp_path):
    """The issue's example rates, all the time (handshake and upload included): the host's
    retries and the board's CRC checks carry the flash and the trial through."""
    from e2e_support import REPO

    emu = start_emulator(faults="corrupt=1e-3,drop=1e-4", seed=9)
    rc, out, err = run_pdfs(["flash", "--port", emu.port, "--policy", str(REPO / "models" / "policy.bin"),
                             "--force"], capsys)
    assert rc == 0, err
    log = tmp_path / "noisy.csv"
    rc, summary, err = _trial(emu.port, log, 3, capsys)
    assert rc == 0, err
    assert summary["end_reason"] == "horizon" and summary["corrupted_frames"] > 0
    emu.stop()
    st = json.loads(emu.status_file.read_text())
    assert st["faults"]["corrupted_bytes_rx"] > 0 and st["faults"]["damaged_frames_tx"] > 0
    # the board counted what the noise did to the host's frames, and the summary says so
    board = summary["board_link"]
    assert board is not None and board["rx_crc_errors"] + board["rx_framing_errors"] > 0
    sent = board_telemetry(emu.capture)
    for r in (r for r in rows_of(log) if r["kind"] == "tel"):
        assert any(row_matches(r, t) for t in sent[r["tel_seq"]]), r


def test_cpu_fault_mid_trial_is_recorded_and_pdfs_info_reports_it(start_emulator, capsys, tmp_path):
    """The sim HAL's model of the board's fault handlers (hal_fault.c): the record survives
    the reset it causes; the trial ends with reset reason 6 (fault), the FAULT event follows
    BOOT, and `pdfs info` shows the record."""
    emu = start_emulator(faults="cpu_fault=2")
    log = tmp_path / "fault.csv"
    rc, summary, err = _trial(emu.port, log, 5, capsys)
    assert rc == 3
    assert "the board reset during the trial (reset reason fault)" in err
    assert summary["end_reason"] == "board_reset" and summary["resets"] == 1
    rows = rows_of(log)
    i_start = next(i for i, r in enumerate(rows) if r["kind"] == "event" and r["event"] == EV_STARTED)
    i_boot = _reset_index(rows, i_start)
    assert rows[i_boot]["value"] == 6                                   # BOOT, reset reason fault
    assert any(r["kind"] == "event" and r["event"] == 10 and r["value"] == 3 for r in rows[i_boot:])  # FAULT, HardFault
    rc, out, err = run_pdfs(["info", "--port", emu.port, "--json"], capsys)
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["reset_reason"] == "fault" and doc["faults_since_power_on"] == 1
    assert doc["last_fault"]["exception"] == "hardfault" and doc["last_fault"]["hfsr"] == "0x40000000"
    assert doc["target"] == {"board": "emulator", "mcu": "host"} and doc["clock"]["source"] == "host"
