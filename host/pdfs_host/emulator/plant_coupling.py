"""The emulated fish's body: the reference plant (pdfs_plant) with the devices the
firmware touches. Servo pulses in, sensor values out.

- servo pulse widths -> `devices.ServoBank` (the servos' own mapping) -> plant setpoints;
- plant `imu_truth()` -> the plant's `ImuModel` (noise, bias) -> `devices.ImuMount` ->
  specific force and angular rate in the sensor frame;
- plant electrical power, averaged over the step just taken (energy difference / time: a
  sensor fed one value per chunk should see the chunk's mean, not a sample of the servo
  loop's millisecond torque ripple, which would alias into the 100 Hz samples) -> the
  plant's battery model (PowerModel.bus) -> bus voltage and current;
- plant pose -> the plant's `Tracker` model (noise, latency, dropouts) -> fixes.

Recording aid (for checking a log's replay, `pdfs plant fit`, docs/plant.md "Fitting"): with
`PDFS_EMU_SERVO_RECORD=FILE` set, every step appends one CSV line to FILE: the plant time before
the step, the pulses (us), the setpoints they became (rad), and the pose and body velocity after
(the Python coupling then runs: lockstep.py turns the C coupling off while it records).

The fish starts away from the tank origin (`START_POSE`, x 1.0 m, y 0.5 m, heading 0.3 rad)
so that the host's trial-frame / tank-frame conversion is exercised on every run.
"""

from __future__ import annotations

import math
import os

import numpy as np

from pdfs_host.emulator.devices import ImuMount, ServoBank
from pdfs_host.errors import PdfsError

START_POSE = (1.0, 0.5, 0.3)


def derive_seed(seed: int, purpose: str) -> int:
    """The project's one seeding path (pdfs_core.seeding), for the emulator's streams."""
    from pdfs_core.seeding import derive_seed as _derive

    return _derive(int(seed), f"emulator.{purpose}")


class PlantCoupling:
    def __init__(self, *, seed: int, flow: str | None = None, start_pose=START_POSE, chunk_us: int = 5000,
                 mount: ImuMount | None = None, servos: ServoBank | None = None, tracker_kwargs: dict | None = None,
                 params=None, imu_bias: dict | None = None) -> None:
        """params: the PlantParams (default the shipped ones); imu_bias: the IMU part's constant
        biases ({"accel_bias_m_s2": 3 floats, "gyro_bias_rad_s": 3 floats}, either optional: an
        overrides file's [imu] table) in place of the ones the IMU model draws from the seed."""
        try:
            from pdfs_plant import FishPlant, FlowSpec, ImuModel, PlantParams, Tracker
            from pdfs_plant.power import PowerModel
        except ImportError as exc:
            raise PdfsError(f"the reference plant (pdfs_plant) cannot be loaded: {exc}",
                            hint="install the plant extra (pip install -e '.[plant]'), or run `bash scripts/setup.sh`") from exc

        flow_spec = FlowSpec.parse(flow) if flow else None
        self.params = params or PlantParams()
        self.plant = FishPlant(params=self.params, flow=flow_spec, seed=derive_seed(seed, "plant"))
        self.plant.reset(seed=derive_seed(seed, "plant.reset"), pose=tuple(float(v) for v in start_pose))
        self.dt = float(self.params.dt)
        # The IMU model draws a new sample (noise, bias walk) at 100 Hz, the rate the firmware
        # samples at; between draws the same error rides on the moving truth (read_imu).
        self._imu_every = max(1, round(10_000 / chunk_us))
        self.imu_model = ImuModel(seed=derive_seed(seed, "imu"), rate_hz=1e6 / (chunk_us * self._imu_every))
        for key, attr in (("accel_bias_m_s2", "accel_bias"), ("gyro_bias_rad_s", "gyro_bias")):
            if imu_bias and key in imu_bias:
                setattr(self.imu_model, attr, np.array(imu_bias[key], dtype=float))
        self._imu_calls = 0
        self._imu_err = (np.zeros(3), np.zeros(3))
        self.tracker = Tracker(seed=derive_seed(seed, "tracker"), **(tracker_kwargs or {}))
        self.servos = servos or ServoBank()
        self.mount = mount or ImuMount()
        self._power_model = PowerModel(self.params)
        self.start_pose = tuple(start_pose)
        self._energy_prev = float(self.plant.energy_j)
        self._mean_power = float(self.plant.power_w())
        self.setpoints = np.zeros(3)
        record = os.environ.get("PDFS_EMU_SERVO_RECORD")
        self._record = open(record, "w", buffering=1) if record else None
        if self._record is not None:
            self._record.write("t,pulse0,pulse1,pulse2,sp0,sp1,sp2,x,y,yaw,u,v,r\n")

    @property
    def recording(self) -> bool:
        """Whether PDFS_EMU_SERVO_RECORD records this plant's steps."""
        return self._record is not None

    def steps_for(self, us: int) -> int:
        n = round(us * 1e-6 / self.dt)
        if n < 1 or abs(n * self.dt - us * 1e-6) > 1e-9:
            raise ValueError(f"a chunk of {us} us is not a whole number of plant steps of {self.dt} s")
        return n

    @property
    def t(self) -> float:
        return float(self.plant.t)

    def step(self, pulses_us, nsteps: int) -> None:
        """Holds the servo commands of these pulses for nsteps plant steps."""
        self.setpoints = self.servos.setpoints(pulses_us)
        t_before = self.t
        self.plant.step(self.setpoints, nsteps)
        if self._record is not None:
            vals = [t_before, *pulses_us, *self.setpoints, *self.plant.pose(), *self.plant.velocity_body()]
            self._record.write(",".join(f"{float(v):.9g}" for v in vals) + "\n")
        e = float(self.plant.energy_j)
        self._mean_power = (e - self._energy_prev) / (nsteps * self.dt)
        self._energy_prev = e

    def read_imu(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(specific force m/s^2, angular rate rad/s, temperature C) in the sensor frame."""
        sf, w = self.plant.imu_truth()
        if self._imu_calls % self._imu_every == 0:
            msf, mw = self.imu_model.measure(sf, w)
            self._imu_err = (msf - sf, mw - w)
        else:
            m = self.imu_model  # np.clip as two ufuncs: the same values (NaN too), half the call cost
            msf = np.minimum(np.maximum(sf + self._imu_err[0], -m.accel_range), m.accel_range)
            mw = np.minimum(np.maximum(w + self._imu_err[1], -m.gyro_range), m.gyro_range)
        self._imu_calls += 1
        msf, mw = self.mount.to_sensor(msf, mw)
        return msf, mw, self.mount.temperature_c

    def power(self) -> tuple[float, float]:
        """(bus voltage V, current A) at the power sensor, mean over the last step."""
        return self._power_model.bus_one(self._mean_power)

    def pose(self) -> tuple[float, float, float]:
        x, y, yaw = self.plant.pose().tolist()
        return x, y, yaw

    def truth(self) -> dict:
        x, y, yaw = self.pose()
        return {"t": self.t, "x": x, "y": y, "yaw": yaw, "energy_j": float(self.plant.energy_j),
                "joint_angles": [float(a) for a in self.plant.joint_angles()]}

    # the same read-outs from a C burst's record of one chunk (fast_chunk.py REC_*: plant steps,
    # x, y, yaw unwrapped, q1..q3, energy), formula for formula FishPlant's t and pose
    def t_from(self, steps: float) -> float:
        return int(steps) * self.plant._e.dt

    @staticmethod
    def pose_from(x: float, y: float, yaw: float) -> tuple[float, float, float]:
        return x, y, math.pi - (math.pi - yaw) % (2.0 * math.pi)

    def truth_from(self, steps, x, y, yaw, q1, q2, q3, energy) -> dict:
        x, y, yaw = self.pose_from(x, y, yaw)
        return {"t": self.t_from(steps), "x": x, "y": y, "yaw": yaw, "energy_j": energy, "joint_angles": [q1, q2, q3]}


def load_plant_overrides(path):
    """The `--plant` overrides file's content (PlantParams values, [imu] biases), or None
    without a file; a bad file, or a dt that does not divide the 1 ms chunks, is one PdfsError."""
    if path is None:
        return None
    from pdfs_plant.overrides import OverridesError, load_overrides

    try:
        ov = load_overrides(path)
    except OverridesError as exc:
        raise PdfsError(f"--plant: {exc}", hint="docs/plant.md, 'Fitting the plant to a fish', lists the keys") from None
    dt = ov.values.get("dt")
    if dt is not None and abs(1e-3 / dt - round(1e-3 / dt)) > 1e-9:
        raise PdfsError(f"--plant: {path}: dt {dt:g} s does not divide the emulator's 1 ms chunks",
                        hint="use a dt of 1 ms / N, or leave dt out")
    return ov
