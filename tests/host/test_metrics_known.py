"""Known-answer tests of the trial metrics (contracts.md 9)."""

import math

import pytest

from pdfs_host.errors import PdfsError
from pdfs_host.metrics import MASS_KG, G, summarize, trapezoid
from pdfs_host.protocol.codes import EventCode, flag_names
from pdfs_host.trial_log import TrialLog


def ev(code, t, value=0, seq=0):
    return {"kind": "event", "host_t": t, "seq": seq, "t_us": int(t * 1e6), "board_t": t, "event": code,
            "value": value}


def tel(i, t, p_mw, seq, tel_dropped=0):
    return {"kind": "tel", "host_t": t, "seq": seq, "t_us": int(round(t * 1e6)), "board_t": t, "tel_seq": i,
            "power_mw": p_mw, "tel_dropped": tel_dropped, "flags": 1, "state": 1}


def fix(t, x, y):
    return {"kind": "fix", "host_t": t, "fix_t": t, "x_m": x, "y_m": y, "yaw_rad": 0.0}


def build(n=1001, power=2000, end=True, target=(3.0, 5.0)):
    rows = [fix(-0.1, 0.0, 0.0)]
    seq = 0
    rows.append(ev(EventCode.TRIAL_STARTED, 0.0, 2, seq))
    for i in range(n):
        seq = (seq + 1) & 0xFF
        t = i * 0.01
        rows.append(tel(i, t, power, seq))
        if i % 5 == 0:
            rows.append(fix(t, 3.0 * t / 10.0, 4.0 * t / 10.0))
    if end:
        seq = (seq + 1) & 0xFF
        rows.append(ev(EventCode.TRIAL_ENDED, 10.0, 0, seq))
    rows.append(fix(10.5, 100.0, 100.0))   # after the end: not x_T
    rows.append({"kind": "link", "host_t": 11.0, "crc_errors": 2, "framing_errors": 1, "bad_messages": 0})
    return TrialLog(path=None, meta={"target_tank": list(target)}, rows=rows, truncated=not end)


def test_trapezoid():
    assert trapezoid([0, 1, 3], [2, 4, 4]) == pytest.approx(3 + 8)


def test_constant_power_straight_line():
    s = summarize(build())
    assert s["energy_j"] == pytest.approx(2.0 * 10.0)
    assert s["duration_s"] == pytest.approx(10.0)
    assert s["samples"] == 1001
    assert s["rate_hz"] == pytest.approx(100.1)
    assert s["distance_m"] == pytest.approx(5.0)          # (0,0) -> (3,4) at t = 10
    assert s["e_pos_m"] == pytest.approx(1.0)             # target (3,5)
    assert s["cot"] == pytest.approx(20.0 / (MASS_KG * G * 5.0))
    assert s["end_reason"] == "horizon" and s["complete"]
    assert (s["lost_frames"], s["crc_errors"], s["framing_errors"], s["corrupted_frames"]) == (0, 2, 1, 3)
    assert s["failsafe_events"] == 0


def test_lost_samples_are_bridged_and_counted():
    log = build()
    # drop 10 telemetry rows in the middle (a link loss) and 5 more the board dropped itself
    rows = [r for r in log.rows if not (r["kind"] == "tel" and 300 <= r["tel_seq"] < 310)]
    for r in rows:
        if r["kind"] == "tel" and 600 <= r["tel_seq"] < 605:
            r["drop"] = True
    rows = [r for r in rows if not r.pop("drop", False)]
    for r in rows:
        if r["kind"] == "tel" and r["tel_seq"] >= 605:
            r["tel_dropped"] = 5
    s = summarize(TrialLog(None, log.meta, rows, False))
    assert s["energy_j"] == pytest.approx(20.0)        # constant power: the trapezoid bridges gaps exactly
    assert s["samples"] == 1001 - 15
    assert s["telemetry_lost"] == 10 and s["board_dropped"] == 5
    assert s["lost_frames"] == 15                       # frame seq gaps (any frame)


def test_seq_wrap_is_not_a_loss_and_a_boot_gap_is_a_reset():
    s = summarize(build(n=700))                         # seq wraps twice
    assert s["lost_frames"] == 0
    log = build(n=300, end=False)
    rows = log.rows[:200] + [ev(EventCode.BOOT, 0.0, 1, seq=0)] + [tel(i, i * 0.01, 2000, i & 255)
                                                                    for i in range(1, 50)]
    s = summarize(TrialLog(None, log.meta, rows, True))
    assert s["end_reason"] == "board_reset" and s["lost_frames"] == 0 and s["resets"] == 1
    assert s["failsafe_breakdown"] == {"BOOT": 1}
    assert not s["complete"]


def test_cot_is_null_below_one_centimetre():
    log = build()
    for r in log.rows[1:]:
        if r["kind"] == "fix":
            r["x_m"], r["y_m"] = 0.002, 0.003
    s = summarize(log)
    assert s["cot"] is None and s["distance_m"] == pytest.approx(math.hypot(0.002, 0.003))


def test_failsafe_events_inside_the_window_are_counted():
    log = build()
    rows = log.rows
    i = next(k for k, r in enumerate(rows) if r.get("tel_seq") == 500)
    rows.insert(i, ev(EventCode.STALE_FIX, 5.0, 0, seq=rows[i]["seq"]))
    for r in rows[i + 1:]:
        if "seq" in r:
            r["seq"] = (r["seq"] + 1) & 0xFF
    rows.insert(0, ev(EventCode.HOST_TIMEOUT, -1.0))     # before the start: not this trial's
    s = summarize(log)
    assert s["failsafe_breakdown"] == {"STALE_FIX": 1} and s["failsafe_events"] == 1


def test_incomplete_log_uses_what_is_there():
    log = build(end=False)
    s = summarize(log)
    assert s["end_reason"] == "incomplete" and not s["complete"]
    assert s["duration_s"] == pytest.approx(10.0)
    # without an end event the last fix in the log counts
    assert s["final_pos"] == [100.0, 100.0]


def test_no_trial_in_log():
    with pytest.raises(PdfsError, match="no trial start"):
        summarize(TrialLog(None, {}, [fix(0, 0, 0)], False))


def test_reset_without_its_boot_frame_ends_the_window_at_the_last_sample():
    log = build(n=300, end=False)
    # the board resets after sample 199: tel_seq and frame seq restart, no BOOT row
    rows = log.rows[: next(i for i, r in enumerate(log.rows) if r.get("tel_seq") == 200)]
    rows += [tel(i, 0.005 + i * 0.01, 2000, (i + 1) & 255) for i in range(50)]
    for r in rows[-50:]:
        r["state"], r["flags"] = 0, 0
    s = summarize(TrialLog(None, log.meta, rows, True))
    assert s["end_reason"] == "board_reset" and s["resets"] == 1 and s["lost_frames"] == 0
    assert s["samples"] == 200 and s["duration_s"] == pytest.approx(1.99)
    assert s["energy_j"] == pytest.approx(2.0 * 1.99)
    assert s["failsafe_breakdown"] == {"BOOT": 1}


def test_lost_end_event_takes_the_reason_from_the_flags():
    log = build(n=400, end=False)
    rows = log.rows
    for r in rows:
        if r["kind"] == "tel" and r["tel_seq"] >= 300:
            r["state"], r["flags"] = 0, 1 << 2   # idle, HOST_TIMEOUT
    s = summarize(TrialLog(None, log.meta, rows, False))
    assert s["end_reason"] == "host_timeout" and s["end_event_lost"]
    assert s["duration_s"] == pytest.approx(3.0) and s["samples"] == 301
    assert s["failsafe_breakdown"] == {"HOST_TIMEOUT": 1}


def test_lost_end_event_takes_the_reason_from_the_end_field():
    """flags bits 11-13 carry the last end reason + 1: a horizon end is known without its event."""
    log = build(n=400, end=False)
    rows = log.rows
    for r in rows:
        if r["kind"] == "tel" and r["tel_seq"] >= 300:
            r["state"], r["flags"] = 0, (0 + 1) << 11   # idle, END = horizon
    s = summarize(TrialLog(None, log.meta, rows, False))
    assert s["end_reason"] == "horizon" and s["end_event_lost"]
    assert s["duration_s"] == pytest.approx(3.0) and s["samples"] == 301
    assert flag_names((2 + 1) << 11 | 1 << 2) == ["HOST_TIMEOUT", "END_HOST_TIMEOUT"]
