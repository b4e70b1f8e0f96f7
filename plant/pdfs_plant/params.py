"""The constants of the reference plant: one frozen dataclass, each field with its source.

Sources are named in the comments: the paper (`seed/pdfs-paper.txt`, appendix D: 25 cm,
1483.9 g, 3 servo joints, f 1-5 Hz, A 10-30 deg), datasheet classes, textbook formulas, or
"calibration" where a value was chosen so that the plant hits the issue's targets (speed
0.5-1.5 BL/s over the action range, St 0.2-0.4 and COT 1-5 near the efficient gaits); how
each calibrated value was found is in docs/plant.md. The geometry and masses live in
fish.xml; the servo, fluid and force constants here override what fish.xml says, so this file
is the one source for them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

__all__ = ["PlantParams", "MJCF_PATH"]

MJCF_PATH = Path(__file__).with_name("fish.xml")


@dataclass(frozen=True)
class PlantParams:
    # ---- simulation -------------------------------------------------------------------
    dt: float = 0.001  # s; issue #4: "time step about 1 ms"
    force_update_steps: int = 5  # the tail force and the medium velocity are recomputed every
    #   5 physics steps (5 ms, zero-order hold) on a fixed grid of the plant's own step count,
    #   so a trajectory does not depend on how a caller chunks step(); 5 ms is 40 updates per
    #   cycle at 5 Hz (docs/plant.md: speed within 1 % of updating every step)
    integrator: str = "implicitfast"  # MuJoCo's integrator (fish.xml's): "implicitfast"
    #   (implicit in the velocity-dependent fluid and damping forces, MuJoCo's advice for fluid
    #   models; the calibrated plant) or "euler" (semi-implicit, implicit in joint damping only:
    #   about 40 % cheaper a step; docs/plant.md, "Throughput", says what it changes)
    mjcf: str = str(MJCF_PATH)  # the MJCF kept in the repo

    # ---- body (paper, appendix D and table 5) -----------------------------------------
    mass_kg: float = 1.4839  # paper: "total weight of 1483.9g"; fish.xml masses sum to it
    body_length_m: float = 0.25  # paper: "body length of 25 cm"
    g: float = 9.81  # m/s^2, as docs/contracts.md section 9 (COT)

    # ---- water ------------------------------------------------------------------------
    water_density: float = 1000.0  # kg/m^3, fresh water
    water_viscosity: float = 1.0e-3  # Pa s, water at 20 C
    drag_scale: float = 0.45  # multiplies the blunt and slender drag coefficients of the body
    #   geoms' fluidcoef in fish.xml (MuJoCo defaults 0.5, 0.25); calibration: the towed
    #   straight fish has C_d A = 0.0010 m^2 (C_d 0.21 on the head's frontal area 0.0047 m^2,
    #   a streamlined body of fineness ~2.5; Hoerner ch. 6: 0.1-0.3), which puts St at the
    #   cheapest gaits at 0.30-0.34 (docs/plant.md)
    # ---- surface wave drag: the fish swims at the surface (its serial radio needs the antenna
    #   in air), so it makes a bow wave. Wave-making drag of a surface-running body rises
    #   steeply towards the hull speed, where the wave length 2 pi U^2 / g equals the body
    #   length (Froude number Fr = U / sqrt(g L) = 1 / sqrt(2 pi) = 0.40), and there exceeds the
    #   submerged drag several times (Hoerner 1965, Fluid-Dynamic Drag, ch. 11; Vogel 1994,
    #   Life in Moving Fluids, ch. 13: surface swimming up to ~5x the submerged drag). Applied at
    #   the head: F = -1/2 rho A_f C_w(Fr) |u| u, A_f the head's frontal area,
    #   C_w = cd_max r^4 / (1 + r^4), r = Fr / fr_hump (the low-Fr rise of wave resistance).
    wave_drag: bool = True
    wave_drag_cd_max: float = 8.0  # C_w at and beyond the hump (frontal area); calibration:
    #   within the action range (U <= 0.46 m/s, r <= 0.73) the wave drag is at most 4x the
    #   submerged drag (the literature's "up to ~5x"); the hump itself is never reached
    wave_drag_fr_hump: float = 0.40  # hull speed
    added_mass_factor: float = 1.0  # scales the strip-theory lateral added mass of each
    #   segment, (4/3) pi rho a c^2 per ellipsoid geom (pi rho (h/2)^2 per length); the
    #   acceleration part of added mass that MuJoCo's fluid model lacks, added as body mass
    #   with its axial share cancelled by an explicit force (docs/plant.md, "Added mass")
    #   MuJoCo's own ellipsoid added mass has only the velocity-dependent terms (no term in
    #   the acceleration); alone it drives the fish tail-first (-0.08 m/s at 2 Hz, 20 deg,
    #   measured, docs/plant.md), so it is switched off when this is > 0.

    # ---- servos: an assumed 20 kg cm class digital hobby servo at 6 V ------------------
    servo_stall_torque_nm: float = 1.96  # 20 kg cm (class rating at 6 V) = 1.96 N m; the
    #   torque limit (actuator forcerange)
    servo_no_load_speed_rad_s: float = math.radians(60.0) / 0.15  # 0.15 s/60 deg at 6 V
    #   = 6.98 rad/s (20 kg cm class, e.g. DS3218-type listings: 0.16 s at 5 V, 0.14 s at
    #   6.8 V; 0.10 s/60 deg is a fast micro-servo figure). The speed limit is the DC motor's
    #   torque-speed line: back-EMF damping stall_torque/no_load_speed on each joint, so the
    #   reachable speed falls with load, as in a real servo (docs/plant.md, "Servo")
    servo_kp_nm_rad: float = 22.5  # full torque at 5 deg error (hobby servo proportional
    #   band of a few degrees); with the damping this is a critically damped ~19 Hz servo
    servo_armature_kgm2: float = 3.0e-4  # reflected rotor inertia: ~2e-8 kg m^2 coreless
    #   rotor x (gear ratio ~120)^2; estimate
    servo_voltage_v: float = 6.0  # servo rail (BEC) voltage
    servo_idle_current_a: float = 0.008  # holding, no motion (digital servo datasheets 5-10 mA)
    servo_no_load_current_a: float = 0.2  # running at no-load speed (datasheets 150-250 mA at
    #   6 V for this class): gear and brush friction, scaled here by |speed| / no-load speed
    servo_gear_efficiency: float = 0.6  # hobby-servo spur gear train, 5 stages of ~0.9
    servo_slew_rad_s: float | None = None  # optional extra setpoint slew limit (rad/s);
    #   None: off, the torque-speed line already limits the speed
    joint_limit_rad: float = math.radians(45.0)  # setpoints are clamped here (firmware
    #   servo layer default +-45 deg, docs/contracts.md section 3)

    # ---- tail force: Lighthill's large-amplitude elongated-body theory ---------------
    fin_span_m: float = 0.09  # caudal fin height (fish.xml fin geom, 2 x 0.045 m)
    fin_semichord_m: float = 0.015  # b in the Wagner reduced time s = U t / b
    thrust_factor: float = 1.0  # multiplies Lighthill's added mass m = pi rho s^2 / 4 at the
    #   trailing edge (calibration knob; 1 = the theory)
    wagner: bool = True  # R. T. Jones' two-state approximation of Wagner's function
    wagner_min_speed_m_s: float = 0.05  # floor of the flow speed in the reduced time, so the
    #   lag stays finite at rest
    # ---- wake memory (appendix E.4): asymmetric recovery after frequency changes --------
    wake_memory: bool = True
    wake_cycles_up: float = 1.0  # cycles for the wake to reorganise after a frequency
    #   increase (E.4: the weak old wake is quickly overrun; "mild deflections")
    wake_cycles_down: float = 4.0  # after a decrease (E.4: "requires multiple cycles to shed
    #   residual swirl")
    wake_loss_up: float = 0.15  # thrust lost per unit of frequency mismatch after an increase
    wake_loss_down: float = 1.0  # after a decrease (E.4: new vortices "heavily affected",
    #   "reduced coherence"); the paper gives no numbers: modelling choice, docs/plant.md
    wake_min_half_period_s: float = 0.03  # tail-beat half cycles shorter than this are noise
    wake_max_half_period_s: float = 1.0  # no zero crossing for this long: the tail is still
    #   (the wake's frequency is then read as 0.5 / this, the state of a fish at rest)
    wake_arm_w_m_s: float = 0.01  # a zero crossing of the fin's lateral velocity w counts only
    #   after |w| has exceeded this since the last counted one: a tail beat, not the jitter of a
    #   still or drifting tail (the swimming tail reaches 0.2-0.6 m/s)

    # ---- electrical power (what the inline INA219-class sensor reads) -----------------
    electronics_idle_w: float = 1.5  # MCU board ~0.15 W, IMU and power sensor ~0.02 W, IR
    #   range sensor ~0.15 W, serial radio link ~0.3-0.5 W at 100 Hz telemetry, LEDs: ~1.0 W at
    #   5 V, drawn through a linear 7.6 V -> 5 V regulator (efficiency 5/7.6 = 0.66): 1.5 W from
    #   the battery; a budget estimate for the paper's head electronics
    bec_efficiency: float = 0.85  # switching regulator from the battery to the 6 V servo rail
    battery_ocv_v: float = 7.6  # 2S LiPo at mid charge (3.8 V per cell)
    battery_r_ohm: float = 0.08  # pack internal resistance plus wiring

    # ------------------------------------------------------------------------------------
    @property
    def servo_damping(self) -> float:
        """Back-EMF damping at the joint, N m s/rad (stall torque / no-load speed)."""
        return self.servo_stall_torque_nm / self.servo_no_load_speed_rad_s

    @property
    def fin_added_mass_per_length(self) -> float:
        """Lighthill's m = pi rho s^2 / 4 at the trailing edge, times thrust_factor, kg/m."""
        return self.thrust_factor * math.pi * self.water_density * self.fin_span_m**2 / 4.0

    def replace(self, **changes) -> "PlantParams":
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)
