"""Independent checks of trial logs for the end-to-end tests: the metrics of
docs/contracts.md section 9 recomputed here from the logged rows (not with
pdfs_host.metrics), and the board's original telemetry decoded from the emulator's TX
capture (with the host's protocol decoder: the one implementation of the protocol)."""

from __future__ import annotations

import math
from pathlib import Path

from pdfs_host.protocol import FrameDecoder, MsgType, Telemetry, decode_message
from pdfs_host.trial_log import read_log

MASS = 1.4839
G = 9.81
EV_STARTED, EV_ENDED, EV_BOOT = 1, 2, 7

TEL_FIELDS = {  # log column -> (Telemetry field, index or None)
    "t_us": ("t_us", None), "tel_seq": ("tel_seq", None),
    "accel_x": ("accel", 0), "accel_y": ("accel", 1), "accel_z": ("accel", 2),
    "gyro_x": ("gyro", 0), "gyro_y": ("gyro", 1), "gyro_z": ("gyro", 2),
    "bus_mv": ("bus_mv", None), "current_0p1ma": ("current_0p1ma", None), "power_mw": ("power_mw", None),
    "setpoint0_cdeg": ("setpoint_cdeg", 0), "setpoint1_cdeg": ("setpoint_cdeg", 1),
    "setpoint2_cdeg": ("setpoint_cdeg", 2), "freq_mhz": ("freq_mhz", None), "amp_cdeg": ("amp_cdeg", None),
    "bias_cdeg": ("bias_cdeg", None), "state": ("state", None), "flags": ("flags", None),
    "tel_dropped": ("tel_dropped", None), "cycle": ("cycle", None),
}


def rows_of(path: str | Path) -> list[dict]:
    return list(read_log(str(path)).rows)


def independent_metrics(rows: list[dict], target: tuple[float, float]) -> dict:
    """e_pos, energy, distance, COT from the rows, as contracts.md section 9 defines them."""
    start = next(i for i, r in enumerate(rows) if r["kind"] == "event" and r["event"] == EV_STARTED)
    end = next(i for i, r in enumerate(rows) if i > start and r["kind"] == "event" and r["event"] in (EV_ENDED, EV_BOOT))
    # contracts.md 9: the samples of the trial are those whose board time lies in
    # [t_start, t_end]; a sample taken just before the start event may be sent after it
    t0, t1 = rows[start]["t_us"], rows[end]["t_us"]
    tel = [r for r in rows[start:end] if r["kind"] == "tel"
           and r["t_us"] >= t0 and (rows[end]["event"] == EV_BOOT or r["t_us"] <= t1)]
    energy = 0.0
    for a, b in zip(tel, tel[1:]):
        energy += 0.5 * (a["power_mw"] + b["power_mw"]) * 1e-3 * (b["t_us"] - a["t_us"]) * 1e-6
    fixes_before = [r for r in rows[:start] if r["kind"] == "fix"]
    x0 = fixes_before[-1] if fixes_before else next(r for r in rows[start:] if r["kind"] == "fix")
    xt = [r for r in rows[:end] if r["kind"] == "fix"][-1]
    e_pos = math.hypot(xt["x_m"] - target[0], xt["y_m"] - target[1])
    dist = math.hypot(xt["x_m"] - x0["x_m"], xt["y_m"] - x0["y_m"])
    return {"e_pos_m": e_pos, "energy_j": energy, "distance_m": dist, "samples": len(tel),
            "cot": energy / (MASS * G * dist) if dist >= 0.01 else None,
            "x_T": (xt["x_m"], xt["y_m"]), "x_0": (x0["x_m"], x0["y_m"])}


def board_telemetry(capture: Path) -> dict[int, list[Telemetry]]:
    """Every TELEMETRY frame the board sent (before faults), by tel_seq (a reset restarts
    the sequence, hence lists)."""
    out: dict[int, list[Telemetry]] = {}
    dec = FrameDecoder()
    for frame in dec.feed(capture.read_bytes()):
        if frame.type == MsgType.TELEMETRY:
            msg = decode_message(frame)
            out.setdefault(msg.tel_seq, []).append(msg)
    assert dec.crc_errors == 0 and dec.framing_errors <= 1     # the board's own stream is clean
    return out


def row_matches(row: dict, tel: Telemetry) -> bool:
    for col, (field, idx) in TEL_FIELDS.items():
        v = getattr(tel, field)
        if idx is not None:
            v = v[idx]
        if row[col] != v:
            return False
    return True
