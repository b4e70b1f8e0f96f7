"""The reference plant: MuJoCo does the rigid bodies, servos, drag and lift; this module adds
the explicit tail force (wake.py), the medium velocity (flow.py) and the power model (power.py).

`FishPlant` is one fish stepped in the caller's thread (the emulator's lockstep plant);
`PlantBatch` is n independent fish stepped together (training). Both run `_Engine` (engine.py) on
the model mjcf.py builds from fish.xml and PlantParams, in one of two backends (`BACKENDS`): "c", the default, runs every step of a call for every fish in C
(cstep.py, csrc/plant_step.c: MuJoCo's C API, the force, power and flow model, a thread pool for a
batch); "python" is engine.py's NumPy engine (`mujoco.rollout` and numpy over the fish, one
fish or a batch alike), the oracle the C one is tested against and the fallback without a
compiler. The same seed, flow and setpoints give the same trajectory for a FishPlant and a
batch's fish (bitwise in either backend; C against Python to float rounding), and each is
bitwise reproducible. Everything is
numpy + mujoco (and a C compiler at first use): no torch.

Timing within a physics step: MuJoCo evaluates the sensors (actuator torque, joint speed,
accelerometer, gyro, velocimeters) at the state the step starts from; the plant integrates
power over those per-step values (left Riemann sum, exact for the held setpoint), and the
accessors that read sensors (`imu_truth`, `power_w`) report the last step's values. The tail
force and medium velocity are updated on a fixed grid of every `force_update_steps` steps of
the plant's own step count, from the latest sensor values, and held in between.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .engine import _G, BACKENDS, _as_rows, _Engine
from .flow import FlowSpec
from .mjcf import SENSOR_LAYOUT, load_model
from .params import PlantParams

__all__ = ["FishPlant", "PlantBatch", "load_model", "SENSOR_LAYOUT", "BACKENDS"]


def _norm_seed(seed):
    if seed is None or isinstance(seed, (np.random.SeedSequence,)):
        return seed
    if isinstance(seed, (int, np.integer)) and seed >= 0:
        return int(seed)
    raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")


class FishPlant:
    """One fish, stepped inline: the emulator's plant (lockstep with its clock).

    `step(setpoints, nsteps)` holds the three servo setpoints (rad) for nsteps physics steps
    of `params.dt`. Deterministic: the same seed, flow and call sequence give bitwise the same
    trajectory, however the steps are chunked.
    """

    def __init__(self, params: PlantParams | None = None, flow: FlowSpec | str | None = None,
                 seed: int | None = 0, backend: str | None = None):
        self.params = params or PlantParams()
        self._e = _Engine(1, self.params, flow, _norm_seed(seed), inline=True, backend=backend)
        self._ix = np.zeros(1, dtype=np.int64)

    @property
    def backend(self) -> str:
        """The engine stepping this fish: "c" or "python" (`BACKENDS`, `resolve_backend`)."""
        return self._e.backend

    @property
    def flow(self) -> FlowSpec:
        return self._e.flow_spec

    def reset(self, seed: int | None = None, pose=(0.0, 0.0, 0.0), velocity=None) -> None:
        """Back to rest at `pose` (x, y, yaw). seed None: the next flow realisation of the
        current stream; an int: re-seed (the same seed gives the same run again).
        velocity: optional initial body velocity (u, v, r), e.g. to start near cruise."""
        self._e.reset(_norm_seed(seed), pose, velocity)

    def step(self, setpoints_rad, nsteps: int = 1) -> None:
        try:
            s0, s1, s2 = setpoints_rad
            n = int(nsteps)
        except (TypeError, ValueError):
            raise ValueError(f"setpoints_rad must be 3 numbers and nsteps an integer, got "
                             f"{setpoints_rad!r}, {nsteps!r}") from None
        if n != nsteps or n < 0:
            raise ValueError(f"nsteps must be a non-negative integer, got {nsteps!r}")
        if not (math.isfinite(s0) and math.isfinite(s1) and math.isfinite(s2)):
            raise ValueError(f"setpoints_rad must be finite, got {setpoints_rad!r}")
        self._e.step_one((s0, s1, s2), n)

    @property
    def t(self) -> float:
        return int(self._e.steps[0]) * self._e.dt

    @property
    def steps(self) -> int:
        return int(self._e.steps[0])

    @property
    def energy_j(self) -> float:
        return float(self._e.energy[0])

    def pose(self) -> np.ndarray:
        x, y, yaw = self._e.state[0, 1:4].tolist()
        # _wrap in scalar form: Python's float % and NumPy's np.mod round the same way
        return np.array((x, y, math.pi - (math.pi - yaw) % (2.0 * math.pi)))

    def velocity_body(self) -> np.ndarray:
        return self._e.velocity_body()[0]

    def joint_angles(self) -> np.ndarray:
        return self._e.joint_angles()[0]

    def joint_velocities(self) -> np.ndarray:
        return self._e.joint_velocities()[0]

    def setpoints(self) -> np.ndarray:
        """The setpoints in force (after the joint limit and any slew limit), rad."""
        return self._e.ctrl[0].copy()

    def power_w(self) -> float:
        return float(self._e.p_last[0])

    def bus_voltage_v(self) -> float:
        return float(self._e.power.bus(self._e.p_last[:1])[0][0])

    def current_a(self) -> float:
        return float(self._e.power.bus(self._e.p_last[:1])[1][0])

    def imu_truth(self) -> tuple[np.ndarray, np.ndarray]:
        sens = self._e.sens[0]
        sf = sens[6:9].copy()
        sf[2] += _G
        return sf, sens[9:12].copy()

    def medium_velocity(self) -> np.ndarray:
        """The water's velocity (world x, y, m/s) in force now."""
        return self._e.wind[0].copy()

    def trailing_edge(self) -> np.ndarray:
        """World (x, y) of the caudal fin's trailing edge, m."""
        return self._e.trailing_edge()[0]

    def wake_state(self) -> dict:
        """Diagnostics of the tail force: tail-beat and wake frequency (Hz), efficiency."""
        tf = self._e.tail
        return {"f_tail": float(tf.f_tail[0]), "f_wake": float(tf.f_wake[0]), "eta": float(tf.eta[0])}

    def tail_force(self) -> np.ndarray:
        """The explicit force on link3 in force now (tail force + added-mass terms): world
        (Fx, Fy) N and torque z N m."""
        x = self._e.xfrc[0, self._e.link3]
        return np.array([x[0], x[1], x[5]])


class PlantBatch:
    """n independent fish stepped together (mujoco.rollout on a thread pool).

    Fish i draws its randomness from child i of `np.random.SeedSequence(seed)`. `flow` is one
    spec for every fish, or a list of specs (one per fish, or fewer dealt out round-robin).
    Accessors return arrays with a leading fish axis; `t`, `energy_j` are (n,) since fish
    stepped through `step(..., idx=...)` or the CycleRunner can be at different times.
    """

    def __init__(self, n: int, params: PlantParams | None = None,
                 flow: FlowSpec | str | None | Sequence[FlowSpec | str] = None,
                 seed: int | None = 0, nthread: int | None = None, backend: str | None = None):
        self.params = params or PlantParams()
        self.n = int(n)
        self._e = _Engine(self.n, self.params, flow, _norm_seed(seed), inline=False, nthread=nthread,
                          backend=backend)
        self._all = np.arange(self.n)

    @property
    def backend(self) -> str:
        """The engine stepping these fish: "c" or "python" (`BACKENDS`, `resolve_backend`)."""
        return self._e.backend

    @property
    def flow(self) -> FlowSpec | None:
        """The flow of every fish; None when they have different flows (see `flows`)."""
        return self._e.flow_spec

    @property
    def flows(self) -> tuple[FlowSpec, ...]:
        """Each fish's flow: `flow` may be a list of specs, one per fish or fewer dealt out
        round-robin (fish i gets flow[i % len(flow)])."""
        return tuple(self._e.flow_specs)

    def close(self) -> None:
        """Stop the rollout thread pool now (it also stops when the batch is collected)."""
        self._e.close()

    def reset(self, seed: int | None = None, pose=None, velocity=None, idx=None) -> None:
        """pose, velocity: (m, 3) or (3,) (x, y, yaw) and body (u, v, r) for the m fish reset;
        default rest at 0. idx: reset only these fish (each to its next flow realisation, the
        others untouched; not with seed). Fish i's sequence of episodes is the same whichever
        other fish are reset with it."""
        self._e.reset(_norm_seed(seed), pose, velocity, idx)

    def step(self, setpoints_rad, nsteps=1, idx=None) -> None:
        """Hold setpoints (n, 3) or (3,) for nsteps (int, or (len(idx),) per fish) steps.
        idx: optional subset of fish (then setpoints have len(idx) rows)."""
        ix = self._all if idx is None else np.asarray(idx, dtype=np.int64).reshape(-1)
        sp = _as_rows(setpoints_rad, len(ix), 3, "setpoints_rad")
        ns = np.asarray(nsteps)
        if ns.dtype.kind not in "iu" and not np.all(ns == np.floor(ns)):
            raise ValueError(f"nsteps must be integers, got {nsteps!r}")
        self._e.step(ix, sp, ns.astype(np.int64))

    @property
    def t(self) -> np.ndarray:
        return self._e.t()

    @property
    def steps(self) -> np.ndarray:
        return self._e.steps.copy()

    @property
    def energy_j(self) -> np.ndarray:
        return self._e.energy.copy()

    def pose(self) -> np.ndarray:
        return self._e.pose()

    def velocity_body(self) -> np.ndarray:
        return self._e.velocity_body()

    def joint_angles(self) -> np.ndarray:
        return self._e.joint_angles()

    def joint_velocities(self) -> np.ndarray:
        return self._e.joint_velocities()

    def setpoints(self) -> np.ndarray:
        return self._e.ctrl.copy()

    def power_w(self) -> np.ndarray:
        return self._e.p_last.copy()

    def bus_voltage_v(self) -> np.ndarray:
        return self._e.power.bus(self._e.p_last)[0]

    def current_a(self) -> np.ndarray:
        return self._e.power.bus(self._e.p_last)[1]

    def imu_truth(self) -> tuple[np.ndarray, np.ndarray]:
        return self._e.imu_truth()

    def medium_velocity(self) -> np.ndarray:
        return self._e.wind.copy()

    def trailing_edge(self) -> np.ndarray:
        return self._e.trailing_edge()

    def tail_force(self) -> np.ndarray:
        x = self._e.xfrc[:, self._e.link3]
        return np.stack([x[:, 0], x[:, 1], x[:, 5]], axis=1)
