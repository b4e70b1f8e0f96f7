"""Trial metrics (docs/contracts.md section 9) computed from a trial log's rows.

``pdfs trial`` prints the summary of the log it has just written, read back from the file,
and ``pdfs metrics LOG`` runs the same function on the same file: the numbers are
identical by construction.

Definitions (all from logged rows, in arrival order):

- trial window: from the board's ``TRIAL_STARTED`` event to its ``TRIAL_ENDED`` event
  (or a ``BOOT`` event: the board reset; or, when the end event was lost, the first
  telemetry row out of the trial state; or the end of the log when it stops early);
  ``duration_s`` is the board-time span from the start event to the end event (or the last
  telemetry sample of the window);
- ``samples``: telemetry rows in the window; ``rate_hz = samples / duration_s``;
- ``energy_j``: trapezoid of ``power_mw`` over the samples' board timestamps (lost samples
  are bridged by the trapezoid);
- ``x_0``: the last fix before the start event (the pose the trial frame is anchored to;
  the first fix after it when there is none); ``x_T``: the last fix logged before the end
  event; ``e_pos_m = ||x_T - target||``, ``distance_m = ||x_T - x_0||`` (tank frame);
- ``cot = energy / (m g distance)``, ``null`` when ``distance_m < 0.01``;
- ``lost_frames``: device frames missing by seq gaps over the whole log (the gap before a
  ``BOOT`` event is a reset, not a loss); ``crc_errors``/``framing_errors``: the host's
  counters (last ``link`` row); ``corrupted_frames`` their sum; ``telemetry_lost``:
  ``tel_seq`` gaps minus ``tel_dropped`` growth (exact: ``tel_dropped`` counts telemetry
  only, protocol v2); ``board_dropped``: ``tel_dropped`` growth, telemetry samples the board
  dropped for lack of TX room;
- ``board_link``: the board's own counters when the trial ended (``INFO``: its transmit
  drops by kind, the CRC/framing errors, seq gaps and retries it saw), from the log's meta;
- ``failsafe_events``: ``HOST_TIMEOUT``, ``STALE_FIX``, ``SENSOR_FAULT`` and ``BOOT``
  events inside the window, plus a reset seen only from ``tel_seq`` going back and an end
  whose event was lost but whose telemetry flags name a failsafe.
"""

from __future__ import annotations

import math
from typing import Any

from pdfs_host.errors import PdfsError
from pdfs_host.protocol.codes import EndReason, EventCode, Flag, State, enum_name, flags_end
from pdfs_host.trial_log import TrialLog

MASS_KG = 1.4839
G = 9.81
MIN_DISTANCE_M = 0.01
FAILSAFE_CODES = (EventCode.HOST_TIMEOUT, EventCode.STALE_FIX, EventCode.SENSOR_FAULT, EventCode.BOOT)
DEVICE_KINDS = ("tel", "cycle", "event", "reply")


def trapezoid(ts: list[float], ys: list[float]) -> float:
    return sum(0.5 * (ys[i] + ys[i - 1]) * (ts[i] - ts[i - 1]) for i in range(1, len(ts)))


def _event(row: dict, code: EventCode) -> bool:
    return row["kind"] == "event" and row.get("event") == code


def _in_trial(row: dict) -> bool:
    return row["kind"] == "tel" and row.get("state") == State.TRIAL


def flags_end_reason(flags: int) -> str | None:
    """The end reason a telemetry frame's flags imply when the TRIAL_ENDED frame was lost: the
    END field (protocol.md, flags bits 11-13), else (older firmware) the failsafe flags."""
    end = flags_end(flags)
    if end is not None:
        return enum_name(EndReason, end).lower()
    if flags & Flag.HOST_TIMEOUT:
        return "host_timeout"
    if flags & Flag.IMU_FAULT:
        return "imu_fault"
    if flags & Flag.POWER_FAULT:
        return "power_fault"
    return None


def find_window(rows: list[dict]) -> tuple[int, int, str]:
    """(start index, end index, end reason) of the trial in ``rows``.

    Start: the ``TRIAL_STARTED`` event, else (its frame lost) the first telemetry row in
    the trial state. End: the ``TRIAL_ENDED`` event; a reset (a ``BOOT`` event, or
    ``tel_seq`` going back when that event was lost too); else (the end event lost) the
    first telemetry row out of the trial state after one in it, whose flags give the
    reason when they can (``HOST_TIMEOUT``, ``IMU_FAULT``, ``POWER_FAULT``); else the end
    of the log."""
    start = next((i for i, r in enumerate(rows) if _event(r, EventCode.TRIAL_STARTED)), None)
    if start is None:
        start = next((i for i, r in enumerate(rows) if _in_trial(r)), None)
    if start is None:
        raise PdfsError("the log holds no trial start (no TRIAL_STARTED event, no telemetry in a trial)",
                        hint="the trial never started on the board; see the log's event and reply rows")
    seen_trial = False
    left_trial = None
    last_tel_seq = None
    for i in range(start, len(rows)):
        r = rows[i]
        reset = i > start and (_event(r, EventCode.BOOT) or (
            r["kind"] == "tel" and last_tel_seq is not None and r["tel_seq"] <= last_tel_seq))
        if reset:
            if left_trial is not None:
                break
            return start, i, "board_reset"
        if i > start and _event(r, EventCode.TRIAL_ENDED):
            return start, i, enum_name(EndReason, r.get("value", -1)).lower()
        if r["kind"] == "tel":
            last_tel_seq = r["tel_seq"]
            if left_trial is None:
                if _in_trial(r):
                    seen_trial = True
                elif seen_trial:
                    left_trial = i
    if left_trial is not None:
        return start, left_trial, flags_end_reason(rows[left_trial].get("flags", 0)) or "end_event_lost"
    return start, len(rows) - 1, "incomplete"


def summarize(log: TrialLog) -> dict[str, Any]:
    rows = log.rows
    start, end, end_reason = find_window(rows)
    window = rows[start:end + 1]
    t_start = rows[start].get("board_t")
    body = window[:-1] if end_reason == "board_reset" else window   # the end row is after the reset
    tel = [r for r in body if r["kind"] == "tel" and "board_t" in r and "power_mw" in r]
    if t_start is None:
        t_start = tel[0]["board_t"] if tel else 0.0
    # only samples at or after the start, before a reset (board time restarts there)
    tel = [r for r in tel if r["board_t"] >= t_start]
    end_row = rows[end]
    end_event_lost = end_row["kind"] == "tel" and end_reason != "board_reset"
    if end_reason not in ("board_reset", "incomplete") and "board_t" in end_row:
        t_end = end_row["board_t"]
        tel = [r for r in tel if r["board_t"] <= t_end]
    else:
        t_end = tel[-1]["board_t"] if tel else t_start
    duration = max(0.0, t_end - t_start)
    ts = [r["board_t"] for r in tel]
    energy = trapezoid(ts, [r["power_mw"] / 1000.0 for r in tel])
    samples = len(tel)

    fixes_before = [r for r in rows[:start] if r["kind"] == "fix"]
    fixes_in = [r for r in window[:-1] if r["kind"] == "fix"] if end_reason != "incomplete" else \
        [r for r in window if r["kind"] == "fix"]
    x0 = fixes_before[-1] if fixes_before else (fixes_in[0] if fixes_in else None)
    xt = fixes_in[-1] if fixes_in else x0
    target = log.meta.get("target_tank")
    e_pos = distance = cot = None
    if xt is not None and target is not None:
        e_pos = math.hypot(xt["x_m"] - target[0], xt["y_m"] - target[1])
    if xt is not None and x0 is not None:
        distance = math.hypot(xt["x_m"] - x0["x_m"], xt["y_m"] - x0["y_m"])
        if distance >= MIN_DISTANCE_M:
            cot = energy / (MASS_KG * G * distance)

    failsafe: dict[str, int] = {}
    for r in window:
        if r["kind"] == "event" and r.get("event") in [c.value for c in FAILSAFE_CODES]:
            name = EventCode(r["event"]).name
            failsafe[name] = failsafe.get(name, 0) + 1

    if end_reason == "board_reset" and not _event(end_row, EventCode.BOOT):
        failsafe["BOOT"] = failsafe.get("BOOT", 0) + 1            # its BOOT frame was lost
    if end_event_lost and end_reason == "host_timeout" and "HOST_TIMEOUT" not in failsafe:
        failsafe["HOST_TIMEOUT"] = 1
    if end_event_lost and end_reason in ("imu_fault", "power_fault") and "SENSOR_FAULT" not in failsafe:
        failsafe["SENSOR_FAULT"] = 1
    link = _link_counters(rows)
    return {
        "e_pos_m": e_pos,
        "cot": cot,
        "energy_j": energy,
        "distance_m": distance,
        "duration_s": duration,
        "samples": samples,
        "rate_hz": samples / duration if duration > 0 else 0.0,
        **link,
        "failsafe_events": sum(failsafe.values()),
        "failsafe_breakdown": failsafe,
        "end_reason": end_reason,
        "end_event_lost": end_event_lost,
        "complete": not log.truncated,
        "mode": log.meta.get("mode"),
        "target_tank": target,
        "target_trial": log.meta.get("target_trial"),
        "start_pos": None if x0 is None else [x0["x_m"], x0["y_m"]],
        "final_pos": None if xt is None else [xt["x_m"], xt["y_m"]],
        "fixes": len([r for r in window if r["kind"] == "fix"]),
        "build_id": log.meta.get("build_id"),
        "policy_hash": log.meta.get("policy_hash"),
        "mass_kg": MASS_KG,
        # the board's own counters at the end (INFO, protocol.md "Counters"), None when the
        # board did not answer then or the log predates them
        "board_link": log.meta.get("board_link"),
    }


def _link_counters(rows: list[dict]) -> dict[str, int]:
    lost = 0
    since_tel = 0          # gaps counted since the last telemetry row
    last_seq = None
    tel_lost = dropped = 0
    last_tel = None
    resets = 0
    link = {"crc_errors": 0, "framing_errors": 0, "bad_messages": 0}
    for r in rows:
        kind = r["kind"]
        if kind == "link":
            link = {k: r.get(k, 0) for k in link}
            continue
        if kind not in DEVICE_KINDS or "seq" not in r:
            continue
        if _event(r, EventCode.BOOT):
            resets += 1
            last_tel = None
            since_tel = 0
        elif last_seq is not None:
            gap = (r["seq"] - last_seq - 1) & 0xFF
            lost += gap
            since_tel += gap
        last_seq = r["seq"]
        if kind == "tel":
            if last_tel is not None and r["tel_seq"] <= last_tel[0]:
                # tel_seq went back: a reset whose BOOT frame was lost; the seq restart
                # since the last sample is not a loss
                resets += 1
                lost -= since_tel
            elif last_tel is not None:
                d = max(0, _tel_dropped(r) - last_tel[1])
                dropped += d
                tel_lost += max(0, r["tel_seq"] - last_tel[0] - 1 - d)
            last_tel = (r["tel_seq"], _tel_dropped(r))
            since_tel = 0
    return {
        "lost_frames": lost,
        "crc_errors": link["crc_errors"],
        "framing_errors": link["framing_errors"],
        "corrupted_frames": link["crc_errors"] + link["framing_errors"],
        "bad_messages": link["bad_messages"],
        "telemetry_lost": tel_lost,
        "board_dropped": dropped,
        "resets": resets,
    }


def _tel_dropped(r: dict) -> int:
    # logs of protocol v1 boards carry tx_dropped (drops of every kind: telemetry_lost of such
    # a log is a lower bound)
    return r.get("tel_dropped", r.get("tx_dropped", 0)) or 0


def _board_line(b: dict[str, int]) -> str:
    drops = ", ".join(f"{k} {b.get('tx_dropped_' + k, 0)}" for k in ("telemetry", "reply", "event", "cycle"))
    return (f"board counters   dropped {drops}; received crc {b.get('rx_crc_errors', 0)}, framing "
            f"{b.get('rx_framing_errors', 0)}, seq gaps {b.get('rx_seq_gaps', 0)}, retries {b.get('rx_retries', 0)} "
            f"(since boot)")


def _num(v: Any, fmt: str, unit: str = "") -> str:
    if v is None:
        return "n/a"
    return f"{v:{fmt}}{unit}"


def format_summary(s: dict[str, Any]) -> str:
    """The human summary (stdout of ``pdfs trial`` / ``pdfs metrics``)."""
    fs = ", ".join(f"{k} {v}" for k, v in sorted(s["failsafe_breakdown"].items())) or "none"
    cot_note = "" if s["cot"] is not None else " (distance < 0.01 m)" if s["distance_m"] is not None else ""
    lines = [
        f"e_pos            {_num(s['e_pos_m'], '.3f', ' m')}",
        f"COT              {_num(s['cot'], '.3f')}{cot_note}",
        f"energy           {_num(s['energy_j'], '.2f', ' J')}",
        f"distance         {_num(s['distance_m'], '.3f', ' m')}",
        f"duration         {_num(s['duration_s'], '.2f', ' s')}",
        f"samples          {s['samples']} ({s['rate_hz']:.1f} Hz effective)",
        f"lost frames      {s['lost_frames']} (telemetry lost on the link {s['telemetry_lost']}, "
        f"dropped on the board {s['board_dropped']})",
        f"corrupted frames {s['corrupted_frames']} (crc {s['crc_errors']}, framing {s['framing_errors']})",
        f"failsafe events  {s['failsafe_events']} ({fs})",
        *([_board_line(s["board_link"])] if s.get("board_link") else []),
        f"end              {s['end_reason']}{'' if s['complete'] else ' (log incomplete)'}",
    ]
    return "\n".join(lines)
