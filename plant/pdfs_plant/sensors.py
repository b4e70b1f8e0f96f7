"""Sensor models on top of the plant's ground truth.

ImuModel: what an MPU-6050 in the head measures, in its own axes (= the body axes: x forward,
y left, z up; docs/contracts.md section 1): specific force (m/s^2, +g on z when level) and
angular rate (rad/s), each with white noise from the datasheet's noise density over the
digital low-pass filter's bandwidth, a constant per-part bias, a slow bias random walk, and
saturation at the full-scale range. Register-level effects (quantisation, the I2C burst) are
the emulator's register model's job (firmware/src/hal/sim/emul_mpu6050.c).

Tracker: the tank's overhead camera / motion capture as the host sees it: fixes (t, x, y, yaw)
of the fish's pose at `rate_hz`, with Gaussian noise, a latency and random dropouts.

Both draw all their randomness from a NumPy generator seeded from `seed`.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

__all__ = ["ImuModel", "Tracker", "G"]

G = 9.80665

# MPU-6050 product specification rev. 3.4 (InvenSense PS-MPU-6000A-00), sections 6.1 and 6.2
ACCEL_NOISE_DENSITY = 400e-6 * G  # 400 ug/sqrt(Hz) -> m/s^2/sqrt(Hz)
GYRO_NOISE_DENSITY = math.radians(0.005)  # 0.005 deg/s/sqrt(Hz) -> rad/s/sqrt(Hz)
ACCEL_BIAS_SIGMA = 0.02 * G  # zero-g output tolerance +-50 mg (X, Y), +-80 mg (Z): a part's
#   offset, drawn once; 20 mg one-sigma
GYRO_BIAS_SIGMA = math.radians(1.0)  # the datasheet's zero-rate output tolerance is +-20 deg/s
#   (uncalibrated, worst case); parts typically sit within a few deg/s: 1 deg/s one-sigma.
#   Pass gyro_bias_sigma to model a worse part
DLPF_BANDWIDTH_HZ = 44.0  # DLPF_CFG = 3 (accel 44 Hz, gyro 42 Hz), suits 100 Hz sampling
ACCEL_RANGE = 2.0 * G  # +-2 g (AFS_SEL = 0)
GYRO_RANGE = math.radians(250.0)  # +-250 deg/s (FS_SEL = 0)


class ImuModel:
    """measure(sf, w) -> (sf_noisy, w_noisy). Inputs (..., 3); the bias is per instance (or per
    fish when n is given: inputs (n, 3))."""

    def __init__(self, seed: int | None = 0, n: int | None = None, rate_hz: float = 100.0,
                 bandwidth_hz: float = DLPF_BANDWIDTH_HZ,
                 accel_noise_density: float = ACCEL_NOISE_DENSITY,
                 gyro_noise_density: float = GYRO_NOISE_DENSITY,
                 accel_bias_sigma: float = ACCEL_BIAS_SIGMA, gyro_bias_sigma: float = GYRO_BIAS_SIGMA,
                 accel_bias_walk: float = 1e-4, gyro_bias_walk: float = math.radians(0.002),
                 accel_range: float = ACCEL_RANGE, gyro_range: float = GYRO_RANGE):
        if rate_hz <= 0 or bandwidth_hz <= 0:
            raise ValueError("rate_hz and bandwidth_hz must be > 0")
        self.rng = np.random.default_rng(seed)
        shape = (3,) if n is None else (int(n), 3)
        # white noise over the filter's equivalent noise bandwidth (first order: pi/2 x -3 dB);
        # sampling the filtered signal at rate_hz keeps that variance (it aliases, it does not
        # vanish)
        enbw = bandwidth_hz * math.pi / 2.0
        self.accel_sigma = accel_noise_density * math.sqrt(enbw)
        self.gyro_sigma = gyro_noise_density * math.sqrt(enbw)
        self.dt = 1.0 / rate_hz
        # per-sample random-walk steps (units/sqrt(s) x sqrt(dt))
        self.accel_walk = accel_bias_walk * math.sqrt(self.dt)
        self.gyro_walk = gyro_bias_walk * math.sqrt(self.dt)
        self.accel_bias = self.rng.normal(0.0, accel_bias_sigma, shape)
        self.gyro_bias = self.rng.normal(0.0, gyro_bias_sigma, shape)
        self.accel_range = accel_range
        self.gyro_range = gyro_range

    def measure(self, sf, w) -> tuple[np.ndarray, np.ndarray]:
        """One sample (call at rate_hz): true specific force and angular rate, body frame."""
        sf = np.asarray(sf, dtype=float)
        w = np.asarray(w, dtype=float)
        r = self.rng
        if self.accel_walk:
            self.accel_bias = self.accel_bias + r.normal(0.0, self.accel_walk, self.accel_bias.shape)
        if self.gyro_walk:
            self.gyro_bias = self.gyro_bias + r.normal(0.0, self.gyro_walk, self.gyro_bias.shape)
        a = sf + self.accel_bias + r.normal(0.0, self.accel_sigma, sf.shape)
        g = w + self.gyro_bias + r.normal(0.0, self.gyro_sigma, w.shape)
        # np.clip's arithmetic as two ufuncs (a third of its call cost; the same values)
        return (np.minimum(np.maximum(a, -self.accel_range), self.accel_range),
                np.minimum(np.maximum(g, -self.gyro_range), self.gyro_range))


class Tracker:
    """Pose fixes at rate_hz with noise, latency and dropouts.

    update(t, pose) is called with the simulation time and the true pose (x, y, yaw) often (at
    least at rate_hz); at each tracker frame time k / rate_hz that has passed, the pose given
    is measured (t_meas = the time of that call), dropped with probability `dropout`, and
    released once t >= t_meas + latency_s. Returns the fixes (t_meas, x, y, yaw) released by
    this call, oldest first; yaw wrapped to (-pi, pi].
    """

    def __init__(self, rate_hz: float = 50.0, noise_m: float = 0.002, noise_yaw: float = 0.01,
                 latency_s: float = 0.03, dropout: float = 0.02, seed: int | None = 0):
        if rate_hz <= 0:
            raise ValueError(f"tracker rate_hz must be > 0, got {rate_hz}")
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"tracker dropout must be in [0, 1), got {dropout}")
        if latency_s < 0 or noise_m < 0 or noise_yaw < 0:
            raise ValueError("tracker latency and noise must be >= 0")
        self.period = 1.0 / rate_hz
        self.noise_m = noise_m
        self.noise_yaw = noise_yaw
        self.latency = latency_s
        self.dropout = dropout
        self.rng = np.random.default_rng(seed)
        self._next = 0  # index of the next frame
        self._pending: deque = deque()
        self.frames = 0
        self.dropped = 0

    def reset(self, t0: float = 0.0) -> None:
        self._next = math.ceil(t0 / self.period - 1e-9)
        self._pending.clear()

    def next_due_t(self) -> float:
        """The earliest time at which `update` does anything (measures a frame or releases a
        fix): `update(t, pose)` with `t + 1e-12 < next_due_t()` returns [] and changes nothing,
        so a caller may skip it (the emulator's lockstep does, once per chunk)."""
        due = self._next * self.period
        if self._pending:
            due = min(due, self._pending[0][0] + self.latency)
        return due

    def update(self, t: float, pose) -> list[tuple[float, float, float, float]]:
        t = float(t)
        if self._next * self.period <= t + 1e-12:
            # one measurement for the frames that came due (a caller slower than the frame
            # rate gets one fix per call, like a camera whose frames are read late)
            self._next = math.floor(t / self.period + 1e-9) + 1
            self.frames += 1
            r = self.rng
            # Python floats from here on: the same IEEE arithmetic as NumPy scalars, a fraction
            # of the cost, and fixes whose numbers format and round as plain floats
            noise = r.normal(0.0, 1.0, 3).tolist()
            keep = r.random() >= self.dropout     # uniform()'s value (0 + 1 * u, the same draw) at a tenth of its cost
            if keep:
                x, y, yaw = (float(v) for v in pose)
                yaw = yaw + self.noise_yaw * noise[2]
                yaw = math.pi - (math.pi - yaw) % (2.0 * math.pi)
                self._pending.append((t, x + self.noise_m * noise[0], y + self.noise_m * noise[1], yaw))
            else:
                self.dropped += 1
        out = []
        while self._pending and self._pending[0][0] + self.latency <= t + 1e-12:
            out.append(self._pending.popleft())
        return out
