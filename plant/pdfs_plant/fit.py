"""System identification of the plant from trial logs (`pdfs plant fit`, docs/plant.md).

Each log (a `LogSeries`: pdfs_host.log_series reads one from a trial log) is replayed through
a FishPlant: its logged joint setpoints, interpolated (PCHIP, which keeps a held zero zero)
onto the 5 ms servo-frame grid, drive the plant from the pose and velocity the first fixes
give (from rest exactly, at the mean of the resting fixes, when the fish is still: `at_rest`,
`rest_pose`); the plant's tracked pose,
IMU and bus power are compared with the log's, and `scipy.optimize.least_squares` (trust
region reflective, log-parameters, bounded) minimises the mismatch over the chosen
PlantParams fields (default `FIT_DEFAULT`).

Residual channels (each divided by a scale: its measured spread, at least a floor, and by
the square root of its sample count, so that every channel weighs the same whatever its rate):

- `surge`, `sway`: the fish's displacement over 0.5 s windows of tracker fixes (one from every
  fix: they overlap), in the body frame of the window's start (so that a heading error early in a replay does not
  spoil every later comparison), and `turn`: the heading change over the same windows;
- `accel_x`, `accel_y`, `gyro_z`: the IMU at every telemetry sample;
- `power`: the bus power at every telemetry sample.

Left out: the first BURN_S of a log whose fish is already moving, and the first ONSET_S after
a start from rest (the plant's hidden states, below what a log resolves: docs/plant.md).

The six IMU biases are fitted by variable projection: for given physics constants, each
bias is the mean of measured minus simulated (accel z and gyro x, y hold only a bias in a
planar fish). Time alignment: telemetry is stamped with board time, fixes with the tracker's
clock at the moment of measurement (its latency is already removed); the offset between the
two clocks is the lag that best aligns the tracker's heading with the integrated gyro
(`clock_offset`), found per log. Uncertainties: the Gauss-Newton covariance at the optimum,
each channel's samples weighted by its residual variance inflated by its residuals'
autocorrelation time (so serially correlated model error does not count as independent
evidence). After the fit, a log whose track the replay cannot follow (its window misfit over
TRACK_FLAG_RATIO times what its fixes' own noise explains: an unknown current, a disturbed
trial) is flagged (`track_misfit`, `FitResult.flagged`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .overrides import FIELD_RANGES, check_value
from .params import PlantParams
from .sensors import ACCEL_RANGE, GYRO_RANGE

__all__ = ["LogSeries", "FitResult", "FIT_DEFAULT", "FITTABLE", "clock_offset", "replay", "fit"]

FIT_DEFAULT = ("drag_scale", "thrust_factor", "added_mass_factor", "servo_kp_nm_rad", "electronics_idle_w")
FITTABLE = tuple(k for k, v in PlantParams().to_dict().items() if isinstance(v, float) and k in FIELD_RANGES
                 and k not in ("dt", "g"))
CHUNK_S = 0.005          # the servo frame: setpoints are held this long (as the emulator's chunk)
# Sample timing of the board (measured on the emulator, docs/plant.md "Fitting"): the setpoint
# a telemetry sample at board time t reports drives the servo frame that starts at
# t + SETPOINT_LAG_S (the pulses are latched at the next frame); its IMU sample and the mean
# power of the chunk before it are the plant's at t + SENSOR_LAG_S.
SETPOINT_LAG_S = 0.005
SENSOR_LAG_S = 0.0
WINDOW_S = 0.5
ONSET_S = 1.5  # left out after the fish starts to swim from rest (prepare)
BURN_S = 2.0   # a log that starts with the fish moving: its first BURN_S are left out of the
#   comparison (the replay starts the plant's hidden states, joints, the Jones lag and the wake
#   memory, afresh; the fish's own carry its last trial's history, docs/plant.md "Fitting")
CHANNELS = ("surge", "sway", "turn", "accel_x", "accel_y", "gyro_z", "power")
FLOORS = {"surge": 0.005, "sway": 0.005, "turn": 0.01, "accel_x": 0.05, "accel_y": 0.05, "gyro_z": 0.02,
          "power": 0.05}
UNITS = {"surge": "m", "sway": "m", "turn": "rad", "accel_x": "m/s^2", "accel_y": "m/s^2", "gyro_z": "rad/s",
         "power": "W"}
BIAS_NAMES = ("accel_bias_m_s2", "gyro_bias_rad_s")
INFORM_STEP = math.log(1.1)   # a parameter whose 10 % change moves the weighted residual by
INFORM_MIN = 0.01             # less than 1 % of the channels' spread is not informed
WEAK_REL_SIGMA = 0.10         # fitted, but with a relative uncertainty above this: "weak"
TRACK_FLAG_RATIO = 1.5        # a log whose track misfit exceeds its fixes' noise by this is flagged
#   (measured on emulator logs: 0.91-1.05 with the flow known, 1.09-1.20 under an unknown +-20 %
#   gust of a known inflow, 3.4-4.5 under an unknown 0.2 Hz wave-maker, 5.6-6.1 under an unknown
#   0.05 m/s inflow; docs/plant.md "Fitting", "Flows")


@dataclass
class LogSeries:
    name: str
    t: np.ndarray            # (n,) board time of the telemetry samples, s
    setpoints: np.ndarray    # (n, 3) joint setpoints, rad
    accel: np.ndarray        # (n, 3) specific force, sensor = body frame, m/s^2
    gyro: np.ndarray         # (n, 3) angular rate, rad/s
    power: np.ndarray        # (n,) bus power, W
    fix_t: np.ndarray        # (m,) tracker time of measurement, s
    fix_xy: np.ndarray       # (m, 2) tank frame, m
    fix_yaw: np.ndarray      # (m,) unwrapped, rad
    mode: str = ""
    emulator: bool = False
    note: str = ""


# ---- clocks ---------------------------------------------------------------------------
def _highpass(x: np.ndarray, n: int) -> np.ndarray:
    k = np.ones(n) / n
    pad = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    return x - np.convolve(pad, k, mode="valid")


def clock_offset(s: LogSeries, search_s: float = 1.0) -> tuple[float, float]:
    """(tracker clock - board clock, s; peak correlation) from the heading: the integrated
    gyro z against the fixes' yaw, both high-passed (1 s moving mean), over lags +-search_s."""
    dt = 0.002
    tb = np.arange(s.t[0], s.t[-1], dt)
    wz = np.interp(tb, s.t, s.gyro[:, 2])
    theta = _highpass(np.cumsum(wz - wz.mean()) * dt, int(1.0 / dt))
    lags = np.arange(-search_s, search_s + dt / 2, dt)
    best = (-2.0, 0.0)
    corr = np.full(len(lags), -2.0)
    for i, lag in enumerate(lags):
        tt = tb + lag
        ok = (tt >= s.fix_t[0]) & (tt <= s.fix_t[-1])
        if ok.sum() < 1.0 / dt:
            continue
        y = _highpass(np.interp(tt[ok], s.fix_t, s.fix_yaw), int(1.0 / dt))
        a = theta[ok]
        den = math.sqrt(float(a @ a) * float(y @ y))
        corr[i] = float(a @ y) / den if den > 0 else -2.0
        if corr[i] > best[0]:
            best = (corr[i], lag)
    i = int(np.argmax(corr))
    lag = lags[i]
    if 0 < i < len(lags) - 1 and min(corr[i - 1], corr[i + 1]) > -2.0:
        c0, c1, c2 = corr[i - 1], corr[i], corr[i + 1]
        den = c0 - 2 * c1 + c2
        if den < 0:
            lag += 0.5 * dt * (c0 - c2) / den
    return float(lag), float(best[0])


# ---- replay ---------------------------------------------------------------------------
@dataclass
class Replay:
    """The plant's outputs on the chunk grid `g` (chunk ends) and the prepared comparisons."""
    g: np.ndarray
    pose: np.ndarray         # (k, 3) at g
    sf: np.ndarray           # (k, 3)
    w: np.ndarray            # (k, 3)
    power: np.ndarray        # (k,) mean power of the chunk ending at g


def _start_state(s: LogSeries, offset: float, t0: float) -> tuple[tuple, tuple]:
    """Pose and body velocity at t0: position and its rate from a line through the fixes of
    [t0 - 0.15, t0 + 0.15] (the head's sway is small), heading from the fixes at t0, yaw rate
    from the gyro at t0 less its bias (the mean gyro less the mean rate of the fixes' heading:
    the tail beat makes the heading's rate useless over a line)."""
    tb = s.fix_t - offset
    sel = (tb >= t0 - 0.15) & (tb <= t0 + 0.15)
    if sel.sum() < 4:
        sel = np.argsort(np.abs(tb - t0))[:8]
    tt = tb[sel] - t0
    A = np.stack([np.ones_like(tt), tt], 1)
    coef, *_ = np.linalg.lstsq(A, s.fix_xy[sel], rcond=None)
    (x, y), (vx, vy) = coef[0], coef[1]
    yaw = float(np.interp(t0, tb, s.fix_yaw))
    span = (s.t >= tb[0]) & (s.t <= tb[-1])
    bias = float(np.mean(s.gyro[span, 2])) - (s.fix_yaw[-1] - s.fix_yaw[0]) / (tb[-1] - tb[0])
    r = float(np.interp(t0, s.t, s.gyro[:, 2])) - bias
    c, sn = math.cos(yaw), math.sin(yaw)
    return (float(x), float(y), yaw), (float(c * vx + sn * vy), float(-sn * vx + c * vy), r)


def _rest_fixes(s: LogSeries, offset: float, t0: float) -> np.ndarray:
    """The fixes from the log's first (at most 1 s before t0) until the setpoints first move."""
    moving = np.flatnonzero(np.any(s.setpoints != 0, axis=1) & (s.t > t0))
    t_move = float(s.t[moving[0]]) if len(moving) else float(s.t[-1])
    tb = s.fix_t - offset
    return np.flatnonzero((tb >= t0 - 1.0) & (tb <= max(t_move, t0 + 0.1) + 0.02))


def at_rest(s: LogSeries, offset: float, t0: float) -> bool:
    """Whether the fish is at rest at t0: its setpoints are zero and the fixes from up to 1 s
    before t0 until it starts to move show it still: a line through them moves under 2 cm/s
    and 0.05 rad/s, or under three standard errors of its slope where the fixes span too short
    a time to tell those apart (a trial begun 0.1 s after the tracker's first fix: four fixes
    with 2 mm / 0.01 rad of noise give a slope of +-0.03 m/s / 0.15 rad/s from noise alone); in
    a gentle current a fish let go at the start drifts far slower. A fish at rest is replayed
    from rest exactly: a velocity estimated from the fixes' noise would stir the tail and wake
    states of the plant, which the real start does not. A moving fish carries hidden states (the
    joints' motion, the Jones lag, the wake memory of its last gait) that the replay starts
    afresh: its first BURN_S are left out of the comparison."""
    if np.any(s.setpoints[s.t <= t0 + 1e-9][-1:] != 0):
        return False
    sel = _rest_fixes(s, offset, t0)
    if len(sel) < 3:
        return False
    tt = s.fix_t[sel] - offset - t0
    A = np.stack([np.ones_like(tt), tt], 1)
    Y = np.column_stack([s.fix_xy[sel], s.fix_yaw[sel]])
    coef, *_ = np.linalg.lstsq(A, Y, rcond=None)
    dof = max(len(sel) - 2, 1)
    sigma = np.sqrt(np.sum((Y - A @ coef) ** 2, axis=0) / dof)      # per column: x, y, yaw
    se = sigma / max(math.sqrt(float(np.sum((tt - tt.mean()) ** 2))), 1e-9)
    speed_se = max(math.hypot(se[0], se[1]), 0.002 / max(float(np.ptp(tt)), 1e-3))
    return math.hypot(coef[1, 0], coef[1, 1]) < max(0.02, 3 * speed_se) and abs(coef[1, 2]) < max(0.05, 3 * se[2])


def rest_pose(s: LogSeries, offset: float, t0: float) -> tuple[float, float, float]:
    """The pose of a fish at rest at t0: the mean of its fixes while it rests (`_rest_fixes`).
    One fix's heading is 0.01 rad off on the emulator's tracker, which turns a replayed 1 m
    of swimming 10 mm aside; the mean of n resting fixes is within 0.01 / sqrt(n)."""
    sel = _rest_fixes(s, offset, t0)
    x, y = s.fix_xy[sel].mean(axis=0)
    return float(x), float(y), float(s.fix_yaw[sel].mean())


def window_of(s: LogSeries, offset: float) -> tuple[float, float]:
    """The board-time span with telemetry and fixes both (less a margin for the sensor lag)."""
    t0 = max(s.t[0], s.fix_t[0] - offset)
    t1 = min(s.t[-1], s.fix_t[-1] - offset) - SENSOR_LAG_S
    return float(t0), float(t1)


def replay(params: PlantParams, s: LogSeries, offset: float = 0.0, flow=None, seed: int = 0) -> Replay:
    from scipy.interpolate import PchipInterpolator

    from .model import FishPlant

    t0, t1 = window_of(s, offset)
    n = int(math.floor((t1 + SENSOR_LAG_S - t0) / CHUNK_S)) + 1
    starts = t0 + CHUNK_S * np.arange(n)
    spl = PchipInterpolator(s.t, s.setpoints, axis=0, extrapolate=True)
    sp = spl(np.clip(starts - SETPOINT_LAG_S, s.t[0], s.t[-1]))
    if at_rest(s, offset, t0):
        pose0, vel0 = rest_pose(s, offset, t0), (0.0, 0.0, 0.0)
    else:
        pose0, vel0 = _start_state(s, offset, t0)
    plant = FishPlant(params=params, flow=flow, seed=seed)
    plant.reset(seed=seed, pose=pose0, velocity=vel0)
    nsteps = int(round(CHUNK_S / params.dt))
    pose = np.empty((n + 1, 3))
    sf = np.empty((n + 1, 3))
    w = np.empty((n + 1, 3))
    energy = np.empty(n + 1)
    pose[0] = plant.pose()
    sf[0], w[0] = plant.imu_truth()
    energy[0] = plant.energy_j
    p0 = plant.power_w()
    for k in range(n):
        a, b, c = sp[k]
        plant.step((float(a), float(b), float(c)), nsteps)
        pose[k + 1] = plant.pose()
        sf[k + 1], w[k + 1] = plant.imu_truth()
        energy[k + 1] = plant.energy_j
    power = np.concatenate([[p0], np.diff(energy) / (nsteps * params.dt)])
    pose[:, 2] = np.unwrap(pose[:, 2])
    return Replay(t0 + CHUNK_S * np.arange(n + 1), pose, sf, w, power)


# ---- the comparison -------------------------------------------------------------------
@dataclass
class Prepared:
    """What a log contributes, fixed for the whole fit: sample indices and measured values."""
    series: LogSeries
    offset: float
    corr: float
    tel: np.ndarray          # indices of telemetry samples inside the window
    win_a: np.ndarray        # fix indices at the windows' starts and ends
    win_b: np.ndarray
    meas: dict = field(default_factory=dict)
    burn: float = 0.0        # seconds left out at the start (the fish was moving)


def prepare(s: LogSeries, offset: float, corr: float) -> Prepared:
    t0, t1 = window_of(s, offset)
    burn = 0.0 if at_rest(s, offset, t0) else BURN_S
    t0 += burn
    # the first ONSET_S of swimming from rest are left out: whether the plant's wake memory
    # counts a zero crossing of the tail's first twitch depends on details below what the
    # logged setpoints resolve (docs/plant.md, "Fitting", "Limits")
    moving = np.flatnonzero(np.any(s.setpoints != 0, axis=1) & (s.t >= t0))
    onset = float(s.t[moving[0]]) if len(moving) and not burn else math.inf
    skip = lambda tt: (tt >= onset) & (tt < onset + ONSET_S)  # noqa: E731
    tel = np.flatnonzero((s.t >= t0) & (s.t <= t1) & ~skip(s.t))
    tb = s.fix_t - offset
    # overlapping windows: one from every fix (WINDOW_S long, to the fix nearest its end), so
    # that each fix's noise enters a few of many windows rather than two of a dozen
    a = np.flatnonzero((tb >= t0) & (tb + WINDOW_S <= t1))
    b = np.clip(np.searchsorted(tb, tb[a] + WINDOW_S), 1, len(tb) - 1)
    b = np.where(np.abs(tb[b - 1] - tb[a] - WINDOW_S) < np.abs(tb[b] - tb[a] - WINDOW_S), b - 1, b)
    near = np.abs(tb[b] - tb[a] - WINDOW_S) <= 0.03
    a, b = a[near], b[near]
    if len(a) < 50 or len(tel) < 100:
        raise ValueError(f"{s.name}: too short to fit: {len(a)} windows of {WINDOW_S:g} s and "
                         f"{len(tel)} telemetry samples with fixes" + (f" after the first {burn:g} s (the fish "
                                                                       "was moving at the start)" if burn else ""))
    keep = ~skip(tb[a]) & ~skip(tb[b]) & ~((tb[a] < onset) & (tb[b] > onset))
    a, b = a[keep], b[keep]
    yaw_a = s.fix_yaw[a]
    d = s.fix_xy[b] - s.fix_xy[a]
    c, sn = np.cos(yaw_a), np.sin(yaw_a)
    meas = {"surge": c * d[:, 0] + sn * d[:, 1], "sway": -sn * d[:, 0] + c * d[:, 1],
            "turn": s.fix_yaw[b] - yaw_a,
            "accel_x": s.accel[tel, 0], "accel_y": s.accel[tel, 1], "gyro_z": s.gyro[tel, 2],
            "power": s.power[tel],
            "bias_accel": s.accel[tel], "bias_gyro": s.gyro[tel]}
    return Prepared(s, offset, corr, tel, a, b, meas, burn)


def simulated(pr: Prepared, rp: Replay) -> dict:
    s = pr.series
    ts = s.t[pr.tel] + SENSOR_LAG_S
    interp = lambda arr: np.stack([np.interp(ts, rp.g, arr[:, i]) for i in range(arr.shape[1])], 1)  # noqa: E731
    sf, w = interp(rp.sf), interp(rp.w)
    tb = s.fix_t - pr.offset
    pa = np.stack([np.interp(tb[pr.win_a], rp.g, rp.pose[:, i]) for i in range(3)], 1)
    pb = np.stack([np.interp(tb[pr.win_b], rp.g, rp.pose[:, i]) for i in range(3)], 1)
    d = pb[:, :2] - pa[:, :2]
    c, sn = np.cos(pa[:, 2]), np.sin(pa[:, 2])
    return {"surge": c * d[:, 0] + sn * d[:, 1], "sway": -sn * d[:, 0] + c * d[:, 1], "turn": pb[:, 2] - pa[:, 2],
            "accel_x": sf[:, 0], "accel_y": sf[:, 1], "gyro_z": w[:, 2],
            "power": np.interp(ts, rp.g, rp.power), "bias_accel": sf, "bias_gyro": w}


def fix_noise(s: LogSeries) -> tuple[float, float]:
    """(position m, heading rad) one-sigma noise of the fixes, from their second differences
    over evenly spaced triples (a fish's motion bends a 50 Hz track far less than the noise:
    a 4.5 Hz head sway of 5 mm adds 1.6 mm to a second difference whose noise is 4.9 mm)."""
    dt = np.diff(s.fix_t)
    even = np.flatnonzero(np.abs(dt[1:] - dt[:-1]) < 0.1 * np.median(dt))
    if len(even) < 10:
        return math.nan, math.nan
    d2 = lambda v: v[even + 2] - 2 * v[even + 1] + v[even]  # noqa: E731
    # median absolute deviation (robust to a turn's few large bends), as a Gaussian sigma
    mad = lambda v: 1.4826 * float(np.median(np.abs(v - np.median(v)))) / math.sqrt(6.0)  # noqa: E731
    return math.hypot(mad(d2(s.fix_xy[:, 0])), mad(d2(s.fix_xy[:, 1]))) / math.sqrt(2.0), mad(d2(s.fix_yaw))


def track_misfit(pr: Prepared, sim: dict) -> tuple[float, float]:
    """(RMS of the window displacement residual, m; what the fixes' own noise explains, m): a
    ratio well above 1 means the replay cannot follow the fish's track (an unmodelled current,
    a collision, a tracker error), not the noise of the fixes."""
    sig_p, sig_y = fix_noise(pr.series)
    rs = np.hypot(sim["surge"] - pr.meas["surge"], sim["sway"] - pr.meas["sway"])
    d2 = pr.meas["surge"] ** 2 + pr.meas["sway"] ** 2
    # each window: the noise of two fixes in x and y, and its frame's heading noise times its length
    expect = np.sqrt(np.mean(4 * sig_p ** 2 + sig_y ** 2 * d2))
    return float(np.sqrt(np.mean(rs ** 2))), float(expect)


def biases(preps: list[Prepared], sims: list[dict]) -> dict:
    """Variable projection: the bias of each IMU axis, mean(measured - simulated) over every log,
    leaving out samples at the sensor's full scale (a saturated sample holds no bias)."""
    acc = np.concatenate([p.meas["bias_accel"] - s["bias_accel"] for p, s in zip(preps, sims)])
    gyr = np.concatenate([p.meas["bias_gyro"] - s["bias_gyro"] for p, s in zip(preps, sims)])
    acc_ok = np.concatenate([np.abs(p.meas["bias_accel"]) < 0.99 * ACCEL_RANGE for p in preps])
    gyr_ok = np.concatenate([np.abs(p.meas["bias_gyro"]) < 0.99 * GYRO_RANGE for p in preps])
    mean = lambda d, ok: np.array([d[ok[:, i], i].mean() if ok[:, i].any() else 0.0 for i in range(3)])  # noqa: E731
    return {"accel_bias_m_s2": mean(acc, acc_ok), "gyro_bias_rad_s": mean(gyr, gyr_ok),
            "_acc": [acc[acc_ok[:, i], i] for i in range(3)], "_gyr": [gyr[gyr_ok[:, i], i] for i in range(3)]}


def channel_residuals(preps: list[Prepared], sims: list[dict], bias: dict) -> dict[str, np.ndarray]:
    """Physical-unit residuals (simulated - measured) of every channel over all logs."""
    off = {"accel_x": bias["accel_bias_m_s2"][0], "accel_y": bias["accel_bias_m_s2"][1],
           "gyro_z": bias["gyro_bias_rad_s"][2]}
    rng = {"accel_x": ACCEL_RANGE, "accel_y": ACCEL_RANGE, "gyro_z": GYRO_RANGE}
    out = {}
    for c in CHANNELS:
        if c in off:  # the sensor's reading: truth + bias, clipped at its full scale
            out[c] = np.concatenate([np.clip(s[c] + off[c], -rng[c], rng[c]) - p.meas[c] for p, s in zip(preps, sims)])
        else:
            out[c] = np.concatenate([s[c] - p.meas[c] for p, s in zip(preps, sims)])
    return out


def _autocorr_time(r: np.ndarray) -> float:
    """1 + 2 sum rho_k up to the first non-positive autocorrelation (at least 1)."""
    r = r - r.mean()
    v = float(r @ r)
    if v <= 0 or len(r) < 4:
        return 1.0
    tau = 1.0
    for k in range(1, len(r) // 4):
        rho = float(r[:-k] @ r[k:]) / v
        if rho <= 0:
            break
        tau += 2 * rho
    return tau


@dataclass
class FitResult:
    names: tuple             # fitted PlantParams fields
    values: dict             # field -> fitted value
    sigma: dict              # field -> one-sigma uncertainty
    prior: dict              # field -> starting value
    not_informed: dict       # field -> why (held at its prior)
    weak: tuple              # fitted fields whose relative uncertainty exceeds WEAK_REL_SIGMA
    flagged: dict            # log name -> why its track is not the replay's (an unknown flow?)
    imu: dict                # BIAS_NAMES -> 3 values
    imu_sigma: dict
    rms_before: dict         # channel -> RMS residual (physical units) at the prior
    rms_after: dict
    logs: list               # per log: name, offset_s, corr, telemetry samples, windows, note
    nfev: int
    cost_before: float
    cost_after: float
    message: str


def fit(series: list[LogSeries], names=FIT_DEFAULT, base: PlantParams | None = None, flow=None, seed: int = 0,
        max_nfev: int = 40, log=lambda text: None) -> FitResult:
    from scipy.optimize import least_squares

    base = base or PlantParams()
    names = tuple(names)
    for nm in names:
        if nm not in FITTABLE:
            raise ValueError(f"{nm} cannot be fitted (fittable: {', '.join(FITTABLE)})")
    preps = []
    for s in series:
        off, corr = clock_offset(s)
        if corr < 0.5:
            if not s.emulator:
                raise ValueError(f"{s.name}: cannot align the tracker's clock with the board's (heading "
                                 f"correlation {corr:.2f}): the fish must swim or turn in the log")
            off = 0.0  # the emulator's tracker runs on its virtual time, which is the board's
        preps.append(prepare(s, off, corr))
    prior = {nm: float(getattr(base, nm)) for nm in names}

    def params_of(x, which) -> PlantParams:
        return base.replace(**{nm: check_value(nm, float(prior[nm] * math.exp(v))) for nm, v in zip(which, x)})

    def sims_of(p: PlantParams) -> list[dict]:
        return [simulated(pr, replay(p, pr.series, pr.offset, flow, seed)) for pr in preps]

    sim0 = sims_of(base)
    b0 = biases(preps, sim0)
    r0 = channel_residuals(preps, sim0, b0)
    meas_all = {c: np.concatenate([p.meas[c] for p in preps]) for c in CHANNELS}
    scale = {c: max(float(np.std(meas_all[c])), FLOORS[c]) * math.sqrt(len(meas_all[c])) for c in CHANNELS}
    used = [c for c in CHANNELS if len(meas_all[c]) > 0]

    def weighted(sims) -> np.ndarray:
        r = channel_residuals(preps, sims, biases(preps, sims))
        return np.concatenate([r[c] / scale[c] for c in used])

    w0 = np.concatenate([r0[c] / scale[c] for c in used])
    # which constants can the logs inform at all: a 10 % step at the prior
    informed, not_informed = [], {}
    for nm in names:
        d = weighted(sims_of(params_of([INFORM_STEP], [nm]))) - w0
        moved = float(np.linalg.norm(d)) / math.sqrt(len(used))
        if moved < INFORM_MIN:
            not_informed[nm] = (f"a 10 % change moves the residuals by {100 * moved:.2f} % of their spread "
                                f"(< {100 * INFORM_MIN:g} %): held at {prior[nm]:g}")
        else:
            informed.append(nm)
        log(f"sensitivity of {nm}: {100 * moved:.2f} %")
    which = tuple(informed)
    lo = np.array([math.log(max(FIELD_RANGES[nm][0], prior[nm] / 4, 1e-9) / prior[nm]) for nm in which])
    hi = np.array([math.log(min(FIELD_RANGES[nm][1], prior[nm] * 4) / prior[nm]) for nm in which])
    nfev = 0

    def fun(x):
        nonlocal nfev
        nfev += 1
        return weighted(sims_of(params_of(x, which)))

    if which:
        res = least_squares(fun, np.zeros(len(which)), bounds=(lo, hi), method="trf", diff_step=1e-3,
                            x_scale=1.0, max_nfev=max_nfev, xtol=1e-4, ftol=1e-6)
        x, jac, message = res.x, res.jac, res.message
    else:
        x, jac, message = np.zeros(0), np.zeros((len(w0), 0)), "no constant is informed by these logs"
    p_fit = params_of(x, which) if which else base
    sim1 = sims_of(p_fit)
    b1 = biases(preps, sim1)
    r1 = channel_residuals(preps, sim1, b1)
    # covariance: per channel, samples weighted by 1 / (residual variance x autocorrelation time)
    values, sigma = dict(prior), {}
    if which:
        off = 0
        info = np.zeros((len(which), len(which)))
        for c in used:
            m = len(meas_all[c])
            jc = jac[off:off + m] * scale[c]      # d(residual in physical units)/dx
            off += m
            var = float(np.mean(r1[c] ** 2)) * _autocorr_time(r1[c])
            if var > 0:
                info += jc.T @ jc / var
        try:
            cov = np.linalg.inv(info)
            sx = np.sqrt(np.maximum(np.diag(cov), 0.0))
        except np.linalg.LinAlgError:
            sx = np.full(len(which), np.inf)
        for nm, v, s_ in zip(which, x, sx):
            values[nm] = prior[nm] * math.exp(v)
            sigma[nm] = values[nm] * float(s_)
    weak = tuple(nm for nm in which if not sigma[nm] <= WEAK_REL_SIGMA * abs(values[nm]))
    imu = {k: [float(v) for v in b1[k]] for k in BIAS_NAMES}
    imu_sigma = {}
    for k, arrs in (("accel_bias_m_s2", b1["_acc"]), ("gyro_bias_rad_s", b1["_gyr"])):
        imu_sigma[k] = [float(np.std(a) * math.sqrt(_autocorr_time(a) / len(a))) if len(a) else float("inf")
                        for a in arrs]
    rms = lambda r: {c: float(np.sqrt(np.mean(r[c] ** 2))) for c in used}  # noqa: E731
    logs, flagged = [], {}
    for p, sim in zip(preps, sim1):
        misfit, noise = track_misfit(p, sim)
        ratio = misfit / noise if noise > 0 else math.inf
        logs.append({"log": p.series.name, "clock_offset_s": round(p.offset, 4), "heading_corr": round(p.corr, 3),
                     "telemetry": int(len(p.tel)), "windows": int(len(p.win_a)), "mode": p.series.mode,
                     "skipped_s": p.burn, "track_misfit_m": round(misfit, 5), "fix_noise_m": round(noise, 5),
                     "note": p.series.note})
        if not ratio <= TRACK_FLAG_RATIO:
            flagged[p.series.name] = (f"its track departs from the replay by {1000 * misfit:.1f} mm RMS per "
                                      f"{WINDOW_S:g} s, {ratio:.1f}x what the fixes' noise explains: a current the "
                                      "fit does not know (give it with --flow) or a disturbed trial; the fitted "
                                      "values are biased while it is in")
    return FitResult(names=which, values={nm: values[nm] for nm in names}, sigma=sigma, prior=prior,
                     not_informed=not_informed, weak=weak, flagged=flagged, imu=imu, imu_sigma=imu_sigma,
                     rms_before=rms(r0),
                     rms_after=rms(r1), logs=logs, nfev=nfev, cost_before=float(0.5 * w0 @ w0),
                     cost_after=float(0.5 * np.sum(weighted(sim1) ** 2)), message=str(message))
