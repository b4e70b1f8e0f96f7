"""The emulated fish's body: the reference plant (pdfs_train.plant) with the devices the
firmware touches. Servo pulses in, sensor values out.

- servo pulse widths -> `devices.ServoBank` (the servos' own mapping) -> plant setpoints;
- plant `imu_truth()` -> the plant's `ImuModel` (noise, bias) -> `devices.ImuMount` ->
  specific force and angular rate in the sensor frame;
- plant electrical power, averaged over the step just taken (energy difference / time: a
  sensor fed one value per chunk should see the chunk's mean, not a sample of the servo
  loop's millisecond torque ripple, which would alias into the 100 Hz samples) -> the
  plant's battery model (PowerModel.bus) -> bus voltage and current;
- plant pose -> the plant's `Tracker` model (noise, latency, dropouts) -> fixes.

The fish starts away from the tank origin (`START_POSE`, x 1.0 m, y 0.5 m, heading 0.3 rad)
so that the host's trial-frame / tank-frame conversion is exercised on every run.
"""

from __future__ import annotations

import numpy as np

from pdfs_host.emulator.devices import ImuMount, ServoBank

START_POSE = (1.0, 0.5, 0.3)


def derive_seed(seed: int, purpose: str) -> int:
    """The project's one seeding path (pdfs_train.seeding), for the emulator's streams."""
    from pdfs_train.seeding import derive_seed as _derive

    return _derive(int(seed), f"emulator.{purpose}")


class PlantCoupling:
    def __init__(self, *, seed: int, flow: str | None = None, start_pose=START_POSE, chunk_us: int = 5000,
                 mount: ImuMount | None = None, servos: ServoBank | None = None, tracker_kwargs: dict | None = None) -> None:
        from pdfs_train.plant import FishPlant, FlowSpec, ImuModel, PlantParams, Tracker
        from pdfs_train.plant.power import PowerModel

        flow_spec = FlowSpec.parse(flow) if flow else None
        self.params = PlantParams()
        self.plant = FishPlant(params=self.params, flow=flow_spec, seed=derive_seed(seed, "plant"))
        self.plant.reset(seed=derive_seed(seed, "plant.reset"), pose=tuple(float(v) for v in start_pose))
        self.dt = float(self.params.dt)
        # measured once per lockstep chunk: the model's bias walk is per call, so it runs at that rate
        self.imu_model = ImuModel(seed=derive_seed(seed, "imu"), rate_hz=1e6 / chunk_us)
        self.tracker = Tracker(seed=derive_seed(seed, "tracker"), **(tracker_kwargs or {}))
        self.servos = servos or ServoBank()
        self.mount = mount or ImuMount()
        self._power_model = PowerModel(self.params)
        self.start_pose = tuple(start_pose)
        self._energy_prev = float(self.plant.energy_j)
        self._mean_power = float(self.plant.power_w())
        self.setpoints = np.zeros(3)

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
        self.plant.step(self.setpoints, nsteps)
        e = float(self.plant.energy_j)
        self._mean_power = (e - self._energy_prev) / (nsteps * self.dt)
        self._energy_prev = e

    def read_imu(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(specific force m/s^2, angular rate rad/s, temperature C) in the sensor frame."""
        sf, w = self.plant.imu_truth()
        sf, w = self.imu_model.measure(sf, w)
        sf, w = self.mount.to_sensor(sf, w)
        return sf, w, self.mount.temperature_c

    def power(self) -> tuple[float, float]:
        """(bus voltage V, current A) at the power sensor, mean over the last step."""
        v, i = self._power_model.bus(self._mean_power)
        return float(v), float(i)

    def pose(self) -> tuple[float, float, float]:
        x, y, yaw = self.plant.pose()
        return float(x), float(y), float(yaw)

    def truth(self) -> dict:
        x, y, yaw = self.pose()
        return {"t": self.t, "x": x, "y": y, "yaw": yaw, "energy_j": float(self.plant.energy_j),
                "joint_angles": [float(a) for a in self.plant.joint_angles()]}
