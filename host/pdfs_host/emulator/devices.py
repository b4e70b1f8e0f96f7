"""The fish's physical devices as the emulator couples them to the plant.

- `Servo`: a hobby servo's own, fixed mapping from the pulse width it receives to the angle
  it goes to. The emulated fish's servos are the ones the firmware's default calibration
  describes (centre 1500 us, 10.3 us/deg, protocol.md parameters 2-7), so a board with
  default parameters points its joints where it means to; a firmware whose calibration
  parameters are changed moves the joints elsewhere, as on the real fish. Pulses outside
  the servo's accepted window (500-2500 us) and a disabled output (0 us) are ignored: the
  servo holds its last position (a digital servo keeps its last command when the signal
  stops).
- `ImuMount`: how the MPU-6050 sits in the head. contracts.md section 1: its axes are the
  body axes, so the default is the identity; another mounting is a rotation
  (sensor <- body) applied to the plant's body-frame specific force and angular rate.

The battery (open-circuit voltage, internal resistance: the bus voltage sags under load) is
part of the plant's electrical model (pdfs_plant.power.PowerModel.bus); the emulator
uses it as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Servo:
    center_us: float = 1500.0
    us_per_deg: float = 10.3
    accept_min_us: float = 500.0
    accept_max_us: float = 2500.0
    angle_rad: float = 0.0         # the position it holds now

    def command(self, pulse_us: int) -> float:
        """The angle (rad) the servo goes to for this pulse width; holds on an invalid pulse."""
        if pulse_us and self.accept_min_us <= pulse_us <= self.accept_max_us:
            self.angle_rad = math.radians((pulse_us - self.center_us) / self.us_per_deg)
        return self.angle_rad


@dataclass
class ServoBank:
    servos: list[Servo] = field(default_factory=lambda: [Servo() for _ in range(3)])

    def __post_init__(self) -> None:
        self._out = np.zeros(len(self.servos))

    def setpoints(self, pulses_us) -> np.ndarray:
        for i, (servo, pulse) in enumerate(zip(self.servos, pulses_us)):
            self._out[i] = servo.command(int(pulse))
        return self._out


@dataclass
class ImuMount:
    """sensor <- body rotation (3x3); identity = axes on the body axes (the contract)."""

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    temperature_c: float = 24.0    # water-cooled head electronics

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=float)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
            raise ValueError("ImuMount.rotation must be a proper 3x3 rotation matrix")
        self.rotation = r
        self._identity = bool(np.array_equal(r, np.eye(3)))

    def to_sensor(self, specific_force_body, gyro_body) -> tuple[np.ndarray, np.ndarray]:
        if self._identity:
            return np.asarray(specific_force_body), np.asarray(gyro_body)
        return self.rotation @ np.asarray(specific_force_body), self.rotation @ np.asarray(gyro_body)
