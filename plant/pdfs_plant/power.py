"""Electrical power model: what the inline power sensor between the battery and the fish reads.

Servo (one per joint): a DC motor behind a gearbox, driven by the servo's own position loop
through an H-bridge. In MuJoCo the position actuator gives the commanded torque
`F = clip(kp (setpoint - q), +-stall)` and the joint damping `c = stall / no_load_speed` is the
back-EMF, so the torque reaching the joint is `tau = F - c omega` (the torque-speed line).
The motor's electrical power is then exactly

    P_motor = V I = F tau / c = tau omega + tau^2 / c        (mechanical + copper loss)

(`I = tau / Kt`, `V = R F / Kt`, `c = Kt Ke / R` at the output shaft). On top: the gearbox
efficiency on positive mechanical power (negative power, the water back-driving the servo, is
dissipated in the bridge and gears, not returned), the no-load friction current scaled by
speed, and the idle current. Per servo:

    P_servo = V I_idle + V I_noload |omega| / omega_0 + max(tau omega, 0) / eta_gear + tau^2 / c

The servo rail comes from a switching regulator (efficiency eta_bec); the electronics draw a
constant idle power. The battery (open-circuit voltage, internal resistance) supplies
`P = P_idle + sum(P_servo) / eta_bec`; the sensor reads the bus voltage `V_bus = V_oc - I R`
and the current `I` with `V_bus I = P`. Power is never below the idle power, so the energy is
never negative and never decreases.
"""

from __future__ import annotations

import math

import numpy as np

from .params import PlantParams

__all__ = ["PowerModel"]


class PowerModel:
    def __init__(self, p: PlantParams):
        self.c = p.servo_damping
        self.inv_c = 1.0 / self.c
        self.inv_eta_g = 1.0 / p.servo_gear_efficiency
        self.p_idle_servo = p.servo_voltage_v * p.servo_idle_current_a
        self.k_friction = p.servo_voltage_v * p.servo_no_load_current_a / p.servo_no_load_speed_rad_s
        self.inv_eta_bec = 1.0 / p.bec_efficiency
        self.p_idle = p.electronics_idle_w
        self.v_oc = p.battery_ocv_v
        self.r_bat = p.battery_r_ohm
        # the highest load the battery can deliver (V_oc^2 / 4R); the model's loads stay far below
        self.p_max = 0.999 * self.v_oc**2 / (4.0 * self.r_bat) if self.r_bat > 0 else np.inf

    def joint_torque(self, f_act: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Torque reaching the joint: commanded torque minus back-EMF damping."""
        return f_act - self.c * omega

    def servo_power(self, f_act: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Electrical power of each servo (W), same shape as the inputs (..., 3)."""
        tau = f_act - self.c * omega
        mech = tau * omega
        return (
            self.p_idle_servo
            + self.k_friction * np.abs(omega)
            + np.maximum(mech, 0.0) * self.inv_eta_g
            + tau * tau * self.inv_c
        )

    def total_power(self, f_act: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Power drawn from the battery (W): inputs (..., 3) -> (...)."""
        ps = self.servo_power(f_act, omega).sum(axis=-1)
        return np.minimum(self.p_idle + ps * self.inv_eta_bec, self.p_max)

    def bus_one(self, power: float) -> tuple[float, float]:
        """`bus` for one load in Python floats (the emulator's per-chunk path): the same
        formulas in the same order."""
        if self.r_bat <= 0:
            return self.v_oc, power / self.v_oc
        disc = math.sqrt(max(self.v_oc**2 - 4.0 * self.r_bat * power, 0.0))
        current = (self.v_oc - disc) / (2.0 * self.r_bat)
        return self.v_oc - current * self.r_bat, current

    def bus(self, power: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(bus voltage V, current A) for a load of `power` W on the battery."""
        power = np.asarray(power, dtype=float)
        if self.r_bat <= 0:
            return np.full(power.shape, self.v_oc), power / self.v_oc
        disc = np.sqrt(np.maximum(self.v_oc**2 - 4.0 * self.r_bat * power, 0.0))
        current = (self.v_oc - disc) / (2.0 * self.r_bat)
        return self.v_oc - current * self.r_bat, current
