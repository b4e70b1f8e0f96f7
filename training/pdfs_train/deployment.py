"""The paper's deployment figures (Table 2, appendix D) from evaluation episodes recorded with
`PlantVecEnv(trace=True)`; the definitions are docs/results.md section 9's.

- **Abnormal episode**: any of
  - `left_tank`: the fish's position crossed a tank wall (the episode ends there);
  - `chatter`: the gait (frequency or amplitude command) reverses by more than CHATTER_JUMP
    (act_v1 units: 1 Hz or 5 deg) in consecutive cycles (up, then down, or the reverse) in
    more than CHATTER_FRACTION of the episode's cycles (episodes of at least CHATTER_MIN_CYCLES);
  - `stall`: outside the success radius, the true distance to the target fell by less than
    STALL_PROGRESS_M over the last STALL_S seconds (checked at every decision from STALL_S on);
  - `nonfinite`: an observation, pose or plant state that is NaN or infinite.
- **Velocity recovery after an inflow gust** (flows with `gust=`): a gust onset is a knot time
  k P of the gust sequence (pdfs_plant.flow: a new value every P s, raised-cosine in between)
  where the inflow speed changes by at least GUST_MIN_FRACTION of its mean by the next knot,
  at least one cycle after the trial start and GUST_TAIL_S before its end. The reference is
  the mean forward speed (over ground, body frame) over the last full cycle before the onset
  (onsets where it is below GUST_MIN_SPEED, a fish not cruising, are skipped);
  the speed's running mean over one such cycle is followed from the onset: the recovery time
  is 0 if it never leaves the band reference +- RECOVERY_BAND, otherwise the time from the onset
  until it is back inside after leaving; an event where it is not back before the next onset
  or the trial's end is counted as not recovered.
- **COT change under a perturbation**: (mean COT under it - mean COT in still water) / the
  still-water mean, over the same tasks (the evaluation draws the same tasks in every
  condition) where both COTs exist (D >= 1 cm).
"""

from __future__ import annotations

import math

import numpy as np

CHATTER_JUMP = 0.5
CHATTER_FRACTION = 0.2
CHATTER_MIN_CYCLES = 5
STALL_S = 10.0
STALL_PROGRESS_M = 0.05
GUST_MIN_FRACTION = 0.1
GUST_TAIL_S = 1.0
RECOVERY_BAND = 0.10
GUST_MIN_SPEED = 0.05


def chatter_fraction(actions: np.ndarray) -> float:
    """Share of cycles whose frequency or amplitude command reverses a jump > CHATTER_JUMP."""
    a = np.asarray(actions, float)[1:, :2]          # row 0 is the trial start's placeholder
    if len(a) < 3:
        return 0.0
    d = np.diff(a, axis=0)
    big = np.abs(d) > CHATTER_JUMP
    rev = big[1:] & big[:-1] & (np.sign(d[1:]) != np.sign(d[:-1]))
    return float(rev.any(1).sum() / len(a))


def stalled(t: np.ndarray, dist: np.ndarray, t0: float, radius: float) -> bool:
    t, dist = np.asarray(t, float), np.asarray(dist, float)
    for k in range(len(t)):
        if t[k] - t0 < STALL_S or dist[k] <= radius:
            continue
        j = np.searchsorted(t, t[k] - STALL_S, side="right") - 1
        if j >= 0 and dist[j] - dist[k] < STALL_PROGRESS_M:
            return True
    return False


def flags(rec: dict, success_radius: float) -> dict:
    """The abnormal-episode flags of one traced episode record."""
    tr = rec["trace"]
    n_cyc = len(tr["t"]) - 1
    ch = chatter_fraction(tr["action"]) if n_cyc >= CHATTER_MIN_CYCLES else 0.0
    out = {"left_tank": bool(rec.get("left_tank", False)),
           "chatter": bool(ch > CHATTER_FRACTION),
           "stall": bool(stalled(tr["t"], tr["dist"], tr["t0"], success_radius)),
           "nonfinite": bool(not np.all(tr["finite"]))}
    out["abnormal"] = any(out.values())
    out["chatter_fraction"] = ch
    return out


def gust_recoveries(rec: dict, flow) -> list[float | None]:
    """Recovery times (s; None: not recovered) of the episode's gust onsets; [] when the flow
    has no gusts. flow: the episode's pdfs_plant.flow.FlowSpec."""
    if flow is None or flow.gust_frac is None or flow.inflow <= 0:
        return []
    sp = rec["speed"]
    if len(sp) < 10:
        return []
    ts, u, wx = sp[:, 0], sp[:, 1], sp[:, 2]
    inflow = -wx
    tr = rec["trace"]
    td = np.asarray(tr["t"], float)
    P = float(flow.gust_period)
    t_end = ts[-1]
    k0 = math.ceil((td[1] if len(td) > 1 else ts[0]) / P)
    onsets = []
    for k in range(k0, int(t_end // P) + 1):
        tk = k * P
        if tk + P > t_end or tk > td[0] + rec["horizon"] - GUST_TAIL_S:
            break
        i0, i1 = np.searchsorted(ts, tk), np.searchsorted(ts, tk + P)
        if i1 >= len(ts):
            break
        if abs(inflow[i1] - inflow[i0]) >= GUST_MIN_FRACTION * flow.inflow:
            onsets.append(tk)
    out: list[float | None] = []
    cs = np.concatenate([[0.0], np.cumsum(u)])
    for j, tk in enumerate(onsets):
        kd = np.searchsorted(td, tk, side="right") - 1      # the last decision at or before the onset
        if kd < 1:
            continue
        c0, c1 = td[kd - 1], td[kd]
        ref_m = (ts > c0) & (ts <= c1)
        if ref_m.sum() < 3:
            continue
        ref = float(u[ref_m].mean())
        if ref < GUST_MIN_SPEED:
            continue
        win = c1 - c0
        t_stop = min(onsets[j + 1] if j + 1 < len(onsets) else t_end, t_end)
        ii = np.nonzero((ts >= tk) & (ts <= t_stop))[0]
        lo = np.searchsorted(ts, ts[ii] - win, side="right")
        run = (cs[ii + 1] - cs[lo]) / (ii + 1 - lo)
        inside = np.abs(run - ref) <= RECOVERY_BAND * abs(ref)
        if inside.all():
            out.append(0.0)
            continue
        first_out = int(np.argmin(inside))
        back = np.nonzero(inside[first_out:])[0]
        out.append(float(ts[ii[first_out + back[0]]] - tk) if len(back) else None)
    return out


def summarize_flags(recs: list[dict]) -> dict:
    fl = [r["flags"] for r in recs if "flags" in r]
    if not fl:
        return {}
    n = len(fl)
    out = {f"{k}_rate": float(np.mean([f[k] for f in fl])) for k in ("abnormal", "left_tank", "chatter", "stall", "nonfinite")}
    out["abnormal_count"] = int(sum(f["abnormal"] for f in fl))
    out["episodes"] = n
    rt = [x for r in recs for x in r.get("gust_recovery", [])]
    if rt:
        ok = [x for x in rt if x is not None]
        out["gust_events"] = len(rt)
        out["gust_recovered_rate"] = float(len(ok) / len(rt))
        hit = [x for x in ok if x > 0]
        out["gust_unaffected_rate"] = float((len(ok) - len(hit)) / len(rt))
        out["gust_recovery_s_median"] = float(np.median(ok)) if ok else None
        out["gust_recovery_s_median_affected"] = float(np.median(hit)) if hit else None
        out["gust_recovery_s_p90"] = float(np.percentile(ok, 90)) if ok else None
        out["gust_within_0_4_s_rate"] = float(np.mean([x is not None and x <= 0.4 for x in rt]))
    return out


def cot_change(recs_flow: list[dict], recs_still: list[dict]) -> tuple[float | None, int]:
    """(mean COT under the flow / mean COT in still water - 1, pairs used) over the tasks
    where both have a COT; records pair by their position (the same task list)."""
    pairs = [(a["cot"], b["cot"]) for a, b in zip(recs_flow, recs_still) if a.get("cot") is not None and b.get("cot") is not None]
    if not pairs:
        return None, 0
    f, s = np.array(pairs).T
    return float(f.mean() / s.mean() - 1.0), len(pairs)
