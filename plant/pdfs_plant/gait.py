"""CycleRunner: the cpg_v1 oscillators driving plant fish, one oscillation cycle per call.

Cycle-locked control (docs/contracts.md section 4): `run_cycle(actions)` applies each fish's
action now (the decision made at its lead wrap, or at trial start with the CPG at rest) and
steps that fish until its lead oscillator wraps again, so each action governs exactly one of
that fish's own cycles. Fish with different frequencies finish at different plant times; a
fish that has wrapped waits (its plant is not stepped) until the call returns.

Board timing: the CPG runs at 1 kHz (the plant's step); the servos get a new setpoint at every
servo frame (`servo_rate_hz`, default 200 Hz = the firmware's default servo_rate_hz), on the
frame grid of each fish's own step count, and hold it in between, as a PWM servo does. The
setpoint of a frame is the CPG output at the frame's first millisecond.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cpg import Cpg
from .engine import _Engine
from .model import FishPlant, PlantBatch

__all__ = ["CycleRunner", "CycleStats"]


@dataclass
class CycleStats:
    """Per fish (leading axis n), over the cycle just run."""

    duration_s: np.ndarray  # (n,) cycle length, s
    t_start: np.ndarray  # (n,) plant time at the start (the decision), s
    t_wrap: np.ndarray  # (n,) plant time of the lead wrap that ended it, s
    start_pose: np.ndarray  # (n, 3) x, y, yaw (world, yaw wrapped)
    end_pose: np.ndarray  # (n, 3)
    displacement: np.ndarray  # (n, 2) world dx, dy, m
    displacement_body: np.ndarray  # (n, 2) in the start heading's frame: forward, left, m
    mean_u: np.ndarray  # (n,) mean forward body velocity over ground, m/s
    mean_v: np.ndarray  # (n,) mean lateral (left +) body velocity, m/s
    mean_r: np.ndarray  # (n,) mean yaw rate, rad/s (= mean IMU gyro z, noise-free)
    mean_imu_yaw_rate: np.ndarray  # (n,) same as mean_r (kept under the brief's name)
    mean_power_w: np.ndarray  # (n,) mean electrical power, W
    energy_j: np.ndarray  # (n,) electrical energy, J
    max_track_err_rad: np.ndarray  # (n,) max |CPG angle - joint angle| at the servo frames
    gait: np.ndarray  # (n, 3) the targets (F Hz, A rad, B rad) during the cycle
    steps: np.ndarray  # (n,) physics steps in the cycle
    complete: np.ndarray  # (n,) bool: ended on a wrap (False: stopped at max_cycle_s)


class _Fleet:
    """PlantBatch, one FishPlant or a list of FishPlants behind one interface."""

    def __init__(self, plants):
        if isinstance(plants, PlantBatch):
            self.batch = plants
            self.engines: list[_Engine] = [plants._e]
            self.n = plants.n
        else:
            fish = [plants] if isinstance(plants, FishPlant) else list(plants)
            if not fish or not all(isinstance(p, FishPlant) for p in fish):
                raise TypeError("CycleRunner needs a PlantBatch, a FishPlant or a list of FishPlants")
            self.batch = None
            self.fish = fish
            self.engines = [p._e for p in fish]
            self.n = len(fish)
        self.dt = self.engines[0].dt

    def _cat(self, get) -> np.ndarray:
        if self.batch is not None:
            return get(self.engines[0])
        return np.concatenate([get(e) for e in self.engines])

    def steps(self):
        return self._cat(lambda e: e.steps)

    def pose(self):
        return self._cat(lambda e: e.pose())

    def joint_angles(self):
        return self._cat(lambda e: e.joint_angles())

    def energy(self):
        return self._cat(lambda e: e.energy)

    def cum(self):
        return self._cat(lambda e: e.cum)

    def step(self, ix: np.ndarray, sp: np.ndarray, nsteps: np.ndarray) -> None:
        if self.batch is not None:
            self.engines[0].step(ix, sp, nsteps)
            return
        for row, i in enumerate(ix):
            if nsteps[row] > 0:
                self.engines[i].step_one(sp[row], int(nsteps[row]))


class CycleRunner:
    def __init__(self, plants, cpg: Cpg | None = None, servo_rate_hz: float = 200.0,
                 max_cycle_s: float = 5.0):
        self.fleet = _Fleet(plants)
        n = self.fleet.n
        self.cpg = cpg if cpg is not None else Cpg(n)
        if self.cpg.n != n:
            raise ValueError(f"Cpg has {self.cpg.n} oscillator chains for {n} fish")
        frame = 1.0 / (servo_rate_hz * self.fleet.dt)
        if servo_rate_hz <= 0 or abs(frame - round(frame)) > 1e-9 or round(frame) < 1:
            raise ValueError(f"servo_rate_hz {servo_rate_hz} must divide the plant rate {1 / self.fleet.dt:g} Hz")
        self.frame = int(round(frame))
        self.max_steps = int(round(max_cycle_s / self.fleet.dt))
        self.n = n
        self._sp = self.cpg.theta().copy()  # setpoints latched at the last servo frame

    def reset(self, idx=None) -> None:
        """Back to the CPG's rest state (the plants are reset by their owner)."""
        self.cpg.reset(idx)
        ix = np.arange(self.n) if idx is None else np.asarray(idx)
        self._sp[ix] = self.cpg.theta()[ix]

    def run_cycle(self, actions) -> CycleStats:
        """Apply actions (n, 3) in [-1, 1] (act_v1) now and run each fish to its next wrap."""
        a = np.asarray(actions, dtype=float)
        if a.shape != (self.n, 3):
            raise ValueError(f"actions must have shape ({self.n}, 3), got {a.shape}")
        self.cpg.apply_action(a)
        return self._run()

    def run_gait(self, gait) -> CycleStats:
        """The same with physical gaits (n, 3): F Hz, A rad, B rad (clamped to act_v1)."""
        g = np.asarray(gait, dtype=float)
        if g.shape == (3,):
            g = np.broadcast_to(g, (self.n, 3))
        self.cpg.apply_gait(g[:, 0], g[:, 1], g[:, 2])
        return self._run()

    def _run(self) -> CycleStats:
        fl, cpg, n, F = self.fleet, self.cpg, self.n, self.frame
        gait = cpg.targets.copy()
        s0 = fl.steps().copy()
        pose0 = fl.pose()
        e0 = fl.energy().copy()
        c0 = fl.cum().copy()
        active = np.ones(n, dtype=bool)
        complete = np.zeros(n, dtype=bool)
        max_err = np.zeros(n)
        taken = np.zeros(n, dtype=np.int64)
        while active.any():
            ix = np.flatnonzero(active)
            steps = fl.steps()
            at_frame = ix[steps[ix] % F == 0]
            if len(at_frame):
                self._sp[at_frame] = cpg.theta()[at_frame]
            lim = F - steps[ix] % F  # to the next frame
            took = np.zeros(len(ix), dtype=np.int64)
            live = np.ones(len(ix), dtype=bool)
            mask = np.zeros(n, dtype=bool)
            for _ in range(int(lim.max())):
                live &= took < lim
                if not live.any():
                    break
                mask[:] = False
                mask[ix[live]] = True
                wr = cpg.step(mask)[ix]
                took[live] += 1
                done = live & wr
                if done.any():
                    complete[ix[done]] = True
                    active[ix[done]] = False
                    live &= ~done
            fl.step(ix, self._sp[ix], took)
            taken[ix] += took
            err = np.abs(cpg.theta()[ix] - fl.joint_angles()[ix]).max(axis=1)
            max_err[ix] = np.maximum(max_err[ix], err)
            runaway = active & (taken >= self.max_steps)
            active &= ~runaway
        steps = fl.steps() - s0
        dur = steps * fl.dt
        t0 = s0 * fl.dt
        pose1 = fl.pose()
        e = fl.energy() - e0
        c = fl.cum() - c0
        inv = 1.0 / np.maximum(dur, 1e-12)
        d = pose1[:, :2] - pose0[:, :2]
        cy, sy = np.cos(pose0[:, 2]), np.sin(pose0[:, 2])
        db = np.stack([cy * d[:, 0] + sy * d[:, 1], -sy * d[:, 0] + cy * d[:, 1]], axis=1)
        mean_r = c[:, 0] * inv
        return CycleStats(
            duration_s=dur, t_start=t0, t_wrap=t0 + dur, start_pose=pose0, end_pose=pose1,
            displacement=d, displacement_body=db, mean_u=c[:, 1] * inv, mean_v=c[:, 2] * inv,
            mean_r=mean_r, mean_imu_yaw_rate=mean_r.copy(), mean_power_w=e * inv, energy_j=e,
            max_track_err_rad=max_err, gait=gait, steps=steps, complete=complete,
        )
