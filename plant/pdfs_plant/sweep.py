"""Steady swimming over a grid of gaits (f, A): speed, power, COT and Strouhal number.

`pdfs plant sweep` prints this table; docs/plant.md quotes it. Every gait is one fish of a
PlantBatch driven by the cpg_v1 oscillators at the board's timing (CPG at 1 kHz, servo frames
at 200 Hz) in still water (or a given flow). Two passes: the first from rest (the CPG ramps up
as on the board) estimates the cruising speed; the second restarts each fish at that speed
with its CPG already converged, runs `duration` s, and measures over the whole cycles of the
second half, so slow gaits (time constants of several seconds) still reach steady state.

Row fields:
  f_hz, amp_deg       the gait (bias 0)
  speed_m_s           mean forward speed over ground along the mean heading
  speed_bl_s          the same in body lengths per second (0.25 m)
  power_w             mean electrical power at the battery (what the inline sensor reads)
  cot                 E / (m g D) over the window, dimensionless (null if D < 1 mm)
  strouhal            f A_tail / U, A_tail the peak-to-peak lateral excursion of the fin's
                      trailing edge about its mean path (null if U < 1 mm/s)
  tail_pp_m           A_tail
  head_yaw_pp_deg     peak-to-peak head yaw oscillation (recoil)
  joint_amp_deg       mean over the joints of the reached amplitude (the servos' output)
  settled             the speed changed by less than 2 % between the window's halves (the
                      second pass is extended up to `max_extend` times until all have)
"""

from __future__ import annotations

import math

import numpy as np

from .cpg import Cpg
from .model import PlantBatch
from .params import PlantParams

__all__ = ["sweep", "DEFAULT_F", "DEFAULT_AMP", "format_table"]

DEFAULT_F = (1.0, 2.0, 3.0, 4.0, 5.0)
DEFAULT_AMP = (10.0, 20.0, 30.0)
SERVO_FRAME_STEPS = 5  # 200 Hz


def _drive(batch: PlantBatch, cpg: Cpg, seconds: float, record: bool):
    e = batch._e
    nframes = int(round(seconds / (SERVO_FRAME_STEPS * e.dt)))
    rec = []
    for _ in range(nframes):
        sp = cpg.theta()
        for _ in range(SERVO_FRAME_STEPS):
            cpg.step()
        batch.step(sp, SERVO_FRAME_STEPS)
        if record:
            rec.append((e.steps[0] * e.dt, e.state[:, 1:4].copy(), e.energy.copy(),
                        e.trailing_edge(), e.state[:, 4:7].copy()))
    return rec


def _terminal_speed(t: np.ndarray, x: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Extrapolated cruising speed from a run-up from rest: cycle-mean speeds u(t) over the
    second half, fitted by du/dt = a - b u^2 (thrust minus quadratic drag), U = sqrt(a / b);
    kept between the last speed and 3 times it."""
    out = np.zeros(x.shape[1])
    for i in range(x.shape[1]):
        period = max(1.0 / f[i], 0.25)
        tc = np.arange(t[len(t) // 2] + period / 2, t[-1] - period / 2, period / 2)
        if len(tc) < 4:
            tc = np.array([t[-1] - period / 2])
        u = (np.interp(tc + period / 2, t, x[:, i]) - np.interp(tc - period / 2, t, x[:, i])) / period
        last = max(float(u[-1]), 0.0)
        if len(u) >= 4:
            du = np.gradient(u, tc)
            a_, nb = np.linalg.lstsq(np.stack([np.ones_like(u), -u * np.abs(u)], axis=1), du, rcond=None)[0]
            if a_ > 0 and nb > 0:
                last = float(np.clip(math.sqrt(a_ / nb), last, 3.0 * last))
        out[i] = last
    return out


def sweep(freqs=DEFAULT_F, amps_deg=DEFAULT_AMP, duration: float = 8.0, warmup: float = 4.0,
          seed: int = 0, params: PlantParams | None = None, flow=None, max_extend: int = 2) -> list[dict]:
    params = params or PlantParams()
    freqs = [float(f) for f in freqs]
    amps = [float(a) for a in amps_deg]
    if not freqs or not amps:
        raise ValueError("need at least one frequency and one amplitude")
    for f in freqs:
        if not 1.0 <= f <= 5.0:
            raise ValueError(f"frequency {f:g} Hz is outside the action range 1..5 Hz")
    for a in amps:
        if not 10.0 <= a <= 30.0:
            raise ValueError(f"amplitude {a:g} deg is outside the action range 10..30 deg")
    if duration < 2.0 or warmup < 0.5:
        raise ValueError("duration must be >= 2 s and warmup >= 0.5 s")
    grid = [(f, a) for f in freqs for a in amps]
    n = len(grid)
    F = np.array([g[0] for g in grid])
    A = np.radians([g[1] for g in grid])
    batch = PlantBatch(n, params, flow, seed=seed)
    cpg = Cpg(n)
    # pass 1: from rest, as on the board
    cpg.queue_gait(F, A, 0.0)
    rec = _drive(batch, cpg, warmup, record=True)
    u_est = _terminal_speed(np.array([r[0] for r in rec]), np.stack([r[1][:, 0] for r in rec]), F)
    # pass 2: restart at that speed with converged oscillators; extended (up to twice) while
    # some gait has not settled
    batch.reset(seed=seed, velocity=np.stack([u_est, np.zeros(n), np.zeros(n)], axis=1))
    cpg.start_steady(F, A, 0.0)
    rec = _drive(batch, cpg, duration, record=True)
    rows = _rows(grid, rec, duration, params)
    for _ in range(max_extend):
        if all(r["settled"] for r in rows):
            break
        rec = _drive(batch, cpg, duration, record=True)
        rows = _rows(grid, rec, duration, params)
    return rows


def _rows(grid, rec, duration, params) -> list[dict]:
    t = np.array([r[0] for r in rec])
    pose = np.stack([r[1] for r in rec])  # (T, n, 3)
    energy = np.stack([r[2] for r in rec])  # (T, n)
    te = np.stack([r[3] for r in rec])  # (T, n, 2)
    q = np.stack([r[4] for r in rec])  # (T, n, 3)
    rows = []
    for i, (f, a_deg) in enumerate(grid):
        ncyc = max(2, int(math.floor((duration / 2.0) * f)))
        j0 = int(np.searchsorted(t, t[-1] - ncyc / f - 1e-9))
        sl = slice(j0, None)
        dt = t[-1] - t[j0]
        dxy = pose[-1, i, :2] - pose[j0, i, :2]
        dist = float(np.hypot(*dxy))
        speed = dist / dt
        # settled: the first and the second half of the window (whole cycles each)
        jm = int(np.searchsorted(t, t[j0] + (ncyc // 2) / f - 1e-9))
        s1 = np.hypot(*(pose[jm, i, :2] - pose[j0, i, :2])) / (t[jm] - t[j0])
        s2 = np.hypot(*(pose[-1, i, :2] - pose[jm, i, :2])) / (t[-1] - t[jm])
        e = float(energy[-1, i] - energy[j0, i])
        power = e / dt
        cot = e / (params.mass_kg * params.g * dist) if dist > 1e-3 else None  # None: no distance
        # tail excursion about the mean path
        direction = dxy / max(dist, 1e-12)
        normal = np.array([-direction[1], direction[0]])
        lat = te[sl, i] @ normal
        tt = t[sl]
        lat = lat - np.polyval(np.polyfit(tt, lat, 1), tt)
        tail_pp = float(np.ptp(lat))
        yaw = pose[sl, i, 2]
        yaw = yaw - np.polyval(np.polyfit(tt, yaw, 1), tt)
        rows.append({
            "f_hz": f, "amp_deg": a_deg,
            "speed_m_s": round(float(speed), 4), "speed_bl_s": round(float(speed) / params.body_length_m, 3),
            "power_w": round(power, 3), "cot": None if cot is None else round(cot, 3),
            "strouhal": round(f * tail_pp / float(speed), 3) if speed > 1e-3 else None,
            "tail_pp_m": round(tail_pp, 4),
            "head_yaw_pp_deg": round(float(np.degrees(np.ptp(yaw))), 1),
            "joint_amp_deg": round(float(np.degrees(np.ptp(q[sl, i], axis=0) / 2).mean()), 1),
            "settled": bool(abs(s2 - s1) <= 0.02 * max(s2, 1e-9)),
        })
    return rows


def format_table(rows: list[dict]) -> str:
    cols = [("f_hz", "f Hz", "{:.1f}"), ("amp_deg", "A deg", "{:.0f}"), ("joint_amp_deg", "A_joint", "{:.1f}"),
            ("speed_m_s", "U m/s", "{:.3f}"), ("speed_bl_s", "U BL/s", "{:.2f}"), ("power_w", "P W", "{:.2f}"),
            ("cot", "COT", "{:.2f}"), ("strouhal", "St", "{:.2f}"), ("tail_pp_m", "A_tail m", "{:.3f}"),
            ("head_yaw_pp_deg", "yaw pp", "{:.1f}"), ("settled", "settled", "{}")]
    cells = [[c[1] for c in cols]] + [["-" if r[c[0]] is None else c[2].format(r[c[0]]) for c in cols]
                                      for r in rows]
    widths = [max(len(row[j]) for row in cells) for j in range(len(cols))]
    lines = ["  ".join(v.rjust(w) for v, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
