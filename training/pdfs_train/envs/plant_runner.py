"""CycleSim: N fish on the reference plant (`pdfs_plant.PlantBatch`), one CPG cycle per
call, with the board's timing: CPG cpg_v1 at 1 kHz, servo setpoints refreshed at 200 Hz (the
firmware's servo_rate_hz default) and held in between, IMU and power sampled at 100 Hz, the
tracker at 50 Hz with latency, noise and dropouts.

The CPG is the plant's `pdfs_plant.Cpg` (cpg_v1 in float64, checked against the firmware's
cpg.c by spec/vectors/cpg_v1.json), advanced one servo chunk at a time per fish
(`Cpg.advance`, in C where the plant's kernels build): fish end their cycles at different
steps, so each fish's oscillator stops exactly at its own wrap. Decisions
are applied at the wrap step itself (contracts.md 4, `Cpg.apply_action`), so training never
queues a gait.

A trial starts at rest: `reset(idx)` stops fish idx (the CPG's stop law), lets them settle
for `settle_s` of plant time, and the trial frame is the pose reached then, as a tank trial
starts from wherever the stopped fish floats (`PlantBatch.reset(idx=...)` would teleport it to
a pose at rest instead, which no tank can do).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pdfs_core.spec.state import STATE_FIELDS

SERVO_MS = 5          # 200 Hz servo refresh
SAMPLE_MS = 10        # 100 Hz IMU / power
TRACKER_MS = 20       # 50 Hz tracker


@dataclass
class CycleResult:
    state: np.ndarray      # (n, S) STATE_FIELDS at the end of the cycle
    start_pose: np.ndarray
    end_pose: np.ndarray
    end_time: np.ndarray
    duration: np.ndarray
    energy_j: np.ndarray
    p_mean: np.ndarray
    u_mean: np.ndarray


class CycleSim:
    def __init__(self, n: int, flow: str | list[str] = "", seed: int = 0, params=None, sensors: bool = False,
                 settle_s: float = 0.5, tracker_noise_m: float = 0.002, tracker_noise_yaw: float = 0.01,
                 tracker_latency_s: float = 0.03, tracker_dropout: float = 0.02, gyro_noise: float = 0.005,
                 gyro_bias_std: float = 0.005, max_cycle_s: float = 3.0):
        from pdfs_plant import Cpg, PlantBatch, PlantParams

        self.n = int(n)
        self.params = params or PlantParams()
        self.batch = PlantBatch(self.n, self.params, flow or None, seed=seed % (2**63), nthread=1)
        self.cpg = Cpg(self.n)
        self.rng = np.random.default_rng(seed)
        self.sensors = sensors
        self.settle_s = settle_s
        self.trk = (tracker_noise_m, tracker_noise_yaw, tracker_latency_s, tracker_dropout)
        self.gyro_noise, self.gyro_bias = gyro_noise, self.rng.normal(0, gyro_bias_std, self.n)
        self.max_cycle_ms = int(max_cycle_s * 1000)
        self.pending: list[list[tuple[float, float, float, float]]] = [[] for _ in range(self.n)]
        self.state = np.zeros((self.n, len(STATE_FIELDS)))
        self.speed_log: list[list[tuple[float, float, float]]] | None = None
        """None, or per fish the 100 Hz samples (t, forward body speed over ground m/s, the water's
        x velocity m/s) since `clear_speed_log`: set by `log_speed()` (the evaluation's gust
        recovery, pdfs_train.deployment)"""

    def log_speed(self) -> None:
        """Record 100 Hz forward speed and water velocity samples from now on (`speed_log`)."""
        self.speed_log = [[] for _ in range(self.n)]

    def clear_speed_log(self, idx) -> None:
        if self.speed_log is not None:
            for i in np.asarray(idx).tolist():
                self.speed_log[i] = []

    # ---- accessors --------------------------------------------------------------------
    def pose(self) -> np.ndarray:
        return self.batch.pose()

    def time(self) -> np.ndarray:
        return self.batch.t

    def energy(self) -> np.ndarray:
        return self.batch.energy_j

    def reset(self, idx=None) -> None:
        """Trial start at rest for fish idx (default: all; at construction the plant is at rest
        at the origin, so the first reset costs nothing)."""
        idx = np.arange(self.n) if idx is None else np.asarray(idx)
        fresh = self.batch.steps[idx] == 0
        moving = idx[~fresh]
        if len(moving):
            self._settle(moving)
        self.cpg.reset(idx)
        self.state[idx] = 0.0

    def _settle(self, idx: np.ndarray) -> None:
        self.cpg.stop(idx)
        m = np.zeros(self.n, bool)
        m[idx] = True
        n_ms = int(self.settle_s * 1000)
        for k in range(0, n_ms, SERVO_MS):
            left = np.where(m, SERVO_MS, 0)
            while left.any():                    # SERVO_MS steps each, through any wrap
                took, _ = self.cpg.advance(left > 0, left)
                left -= took
            self.batch.step(self.cpg.theta()[idx], SERVO_MS, idx=idx)
        for i in idx:
            self.pending[i] = []

    # ---- the cycle -----------------------------------------------------------------------
    def prime_tracker(self, idx, board) -> None:
        """The board has the tracker's latest fix at trial start (the tracker runs all the
        time): one fix of the current pose, received up to one tracker period ago."""
        pose = self.pose()
        t = self.time()
        noise_m, noise_yaw, lat, _ = self.trk
        for i in np.asarray(idx):
            age = self.rng.uniform(0, TRACKER_MS / 1000)
            board.on_fix(int(i), t[i] - age, pose[i, 0] + self.rng.normal(0, noise_m),
                         pose[i, 1] + self.rng.normal(0, noise_m), _wrap(pose[i, 2] + self.rng.normal(0, noise_yaw)))

    def run_cycle(self, actions: np.ndarray, board=None) -> CycleResult:
        """Applies actions (n, 3) now and runs every fish to its next lead wrap."""
        n = self.n
        all_ix = np.arange(n)
        self.cpg.apply_action(np.asarray(actions, float), all_ix)
        b = self.batch
        start_pose = b.pose().copy()
        t_start = b.t.copy()
        e_start = b.energy_j.copy()
        active = np.ones(n, bool)
        ms = np.zeros(n, np.int64)
        th_sum = np.zeros((n, 3))
        vel_sum = np.zeros((n, 3))
        vel_cnt = np.zeros(n)
        steps0 = b.steps.copy()
        while active.any():
            # advance every active fish to its next servo tick or its wrap, whichever first
            ix = np.nonzero(active)[0]
            sp = self.cpg.theta()[ix]                       # setpoint latched at this tick
            lim = SERVO_MS - (b.steps % SERVO_MS)
            took, wr = self.cpg.advance(active, lim)       # to the tick, or the wrap if sooner
            active &= ~wr
            b.step(sp, took[ix], idx=ix)
            ms[ix] += took[ix]
            v = b.velocity_body()
            vel_sum[ix] += v[ix] * took[ix, None]
            vel_cnt[ix] += took[ix]
            if self.sensors and board is not None:
                self._sense(ix, board)
            if self.speed_log is not None:
                self._log_speed(ix, v)
            runaway = ms >= self.max_cycle_ms
            if runaway.any():
                active &= ~runaway
        end_pose = b.pose().copy()
        t_end = b.t.copy()
        dur = t_end - t_start
        energy = b.energy_j - e_start
        p_mean = energy / np.maximum(dur, 1e-9)
        mean_v = vel_sum / np.maximum(vel_cnt, 1)[:, None]
        v_end = b.velocity_body()
        st = np.zeros((n, len(STATE_FIELDS)))
        st[:, 0:3] = mean_v
        st[:, 3] = p_mean
        st[:, 4] = dur
        st[:, 5:8] = v_end
        self.state = st
        del th_sum, steps0
        return CycleResult(st.astype(np.float32), start_pose, end_pose, t_end, dur, energy, p_mean, mean_v[:, 0])

    def _log_speed(self, ix: np.ndarray, v: np.ndarray) -> None:
        b = self.batch
        due = ix[b.steps[ix] % SAMPLE_MS == 0]
        if len(due):
            t, w = b.t, b.medium_velocity()
            for i in due.tolist():
                self.speed_log[i].append((float(t[i]), float(v[i, 0]), float(w[i, 0])))

    def _sense(self, ix: np.ndarray, board) -> None:
        """After a chunk: the 100 Hz samples and the tracker fixes that fall due."""
        b = self.batch
        steps = b.steps[ix]
        due = steps % SAMPLE_MS == 0
        if due.any():
            _, w = b.imu_truth()
            pw = b.power_w()
            i = ix[due]
            gz = w[i, 2] + self.gyro_bias[i] + self.rng.normal(0, self.gyro_noise, len(i))
            mask = np.zeros(self.n, bool)
            mask[i] = True
            gfull = np.zeros(self.n); gfull[i] = gz
            board.on_sample(gfull, pw, mask)
        tdue = steps % TRACKER_MS == 0
        noise_m, noise_yaw, lat, drop = self.trk
        t = b.t
        pose = b.pose()
        for i in ix[tdue]:
            if self.rng.uniform() >= drop:
                self.pending[i].append((t[i] + lat, pose[i, 0] + self.rng.normal(0, noise_m),
                                        pose[i, 1] + self.rng.normal(0, noise_m),
                                        _wrap(pose[i, 2] + self.rng.normal(0, noise_yaw))))
        for i in ix:
            q = self.pending[i]
            while q and q[0][0] <= t[i] + 1e-12:
                tr, x, y, yaw = q.pop(0)
                board.on_fix(int(i), tr, x, y, yaw)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
