"""fish.xml with PlantParams applied: the MuJoCo model of the reference plant (timestep,
integrator, water, servos, drag, the strip-theory added mass), checked against the sensor
layout the engines read (engine.SENSOR_LAYOUT)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .params import PlantParams

#: sensordata layout of fish.xml (checked at load)
SENSOR_LAYOUT = {
    "tau1": 0, "tau2": 1, "tau3": 2,  # actuator (commanded) torque, N m
    "w1": 3, "w2": 4, "w3": 5,  # joint speed, rad/s
    "acc": 6,  # head IMU site, linear acceleration (m/s^2, site frame), 3
    "gyro": 9,  # head IMU site, angular velocity (rad/s, site frame), 3
    "head_vel": 12,  # head IMU site, linear velocity over ground (site frame), 3
    "te_vel": 15,  # fin trailing edge, linear velocity over ground (fin frame), 3
    "acc1": 18, "acc2": 21, "acc3": 24,  # link COM accelerations (link frames), 3 each
    "vel1": 27, "vel2": 30, "vel3": 33,  # link COM velocities over ground (link frames), 3 each
}

INTEGRATORS = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST, "euler": mujoco.mjtIntegrator.mjINT_EULER}

BODIES = ("head", "link1", "link2", "link3")


def added_mass(spec: "mujoco.MjSpec", p: PlantParams) -> dict[str, tuple[float, float]]:
    """Lateral added mass (kg) and its yaw inertia about the body's COM (kg m^2), per body.

    Strip theory: a section of height h moving sideways carries pi rho (h/2)^2 per unit length
    (the 2-D flat plate / ellipse value, independent of the width); over an ellipsoid geom of
    half length a and half height c this integrates to (4/3) pi rho a c^2. Yaw inertia: a^2/5 of
    it about the geom's centre plus the parallel-axis term to the body's COM.
    """
    out = {}
    for name in BODIES:
        b = spec.body(name)
        ma = 0.0
        iz = 0.0
        for g in spec.geoms:
            if g.parent.name != name:
                continue
            a, c = float(g.size[0]), float(g.size[2])
            mg = p.added_mass_factor * (4.0 / 3.0) * math.pi * p.water_density * a * c * c
            d = float(g.pos[0] - b.ipos[0])
            ma += mg
            iz += mg * (a * a / 5.0 + d * d)
        out[name] = (ma, iz)
    return out


def load_model(p: PlantParams) -> mujoco.MjModel:
    """fish.xml with PlantParams applied (timestep, water, servos, drag, added mass)."""
    spec = mujoco.MjSpec.from_file(p.mjcf)
    total = sum(spec.body(b).mass for b in BODIES)
    if abs(total - p.mass_kg) > 1e-6:
        raise ValueError(f"{p.mjcf}: body masses sum to {total} kg, PlantParams.mass_kg is {p.mass_kg}")
    if p.added_mass_factor > 0:
        for name, (ma, iz) in added_mass(spec, p).items():
            b = spec.body(name)
            b.mass = b.mass + ma  # at the body's COM; the axial part is cancelled (see _Engine)
            b.inertia = b.inertia + np.array([iz, iz, iz])
    m = spec.compile()
    m.opt.timestep = p.dt
    if p.integrator not in INTEGRATORS:
        raise ValueError(f"PlantParams.integrator must be one of {', '.join(INTEGRATORS)}, got {p.integrator!r}")
    m.opt.integrator = INTEGRATORS[p.integrator]
    m.opt.density = p.water_density
    m.opt.viscosity = p.water_viscosity
    kp = p.servo_kp_nm_rad
    m.actuator_gainprm[:, 0] = kp
    m.actuator_biasprm[:, :3] = (0.0, -kp, 0.0)
    m.actuator_forcelimited[:] = 1
    m.actuator_forcerange[:] = (-p.servo_stall_torque_nm, p.servo_stall_torque_nm)
    m.actuator_ctrllimited[:] = 1
    m.actuator_ctrlrange[:] = (-p.joint_limit_rad, p.joint_limit_rad)
    for j in ("j1", "j2", "j3"):
        dof = m.joint(j).dofadr[0]
        m.dof_damping[dof] = p.servo_damping
        m.dof_armature[dof] = p.servo_armature_kgm2
    m.geom_fluid[:, 1:3] *= p.drag_scale  # blunt and slender drag coefficients
    if p.added_mass_factor > 0:
        m.geom_fluid[:, 6:12] = 0.0  # MuJoCo's velocity-only virtual mass and inertia: replaced
    for name, adr in SENSOR_LAYOUT.items():
        if m.sensor(name).adr[0] != adr:
            raise ValueError(f"{p.mjcf}: sensor {name} at {m.sensor(name).adr[0]}, expected {adr}")
    return m
