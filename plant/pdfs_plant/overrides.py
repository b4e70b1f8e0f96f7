"""PlantParams overrides in a TOML file: a lab's fitted fish (`pdfs plant fit` writes one).

    # fitted by pdfs plant fit ...
    drag_scale = 0.61
    thrust_factor = 1.12

    [imu]                         # optional: the IMU part's constant biases (sensor frame)
    accel_bias_m_s2 = [0.12, -0.21, 0.05]
    gyro_bias_rad_s = [0.0125, 0.0141, 0.0347]

Top-level keys are PlantParams field names, one line each; a key that is not a field, a value
of the wrong type or outside the field's range is refused with one line naming the field
(`OverridesError`). The `[imu]` table is not PlantParams: the biases are state of the sensor
model (`sensors.ImuModel`), which draws them from its seed; the emulator replaces the drawn
biases with these (`pdfs emulate --plant FILE`). The training environments draw their own.

Accepted by `pdfs emulate --plant`, `pdfs plant sweep --plant` and the training config's
`task.plant_file` (docs/plant.md, "Fitting the plant to a fish").
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import fields
from pathlib import Path

from .mjcf import INTEGRATORS as MJCF_INTEGRATORS
from .params import PlantParams

__all__ = ["OverridesError", "PlantOverrides", "load_overrides", "format_overrides", "FIELD_RANGES"]


class OverridesError(ValueError):
    """A plant overrides file that cannot be used; the message is one line naming the field."""


# (lo, hi) of each numeric field; a value must lie in [lo, hi]. Bounds are physical sanity
# limits (a factor of about 20 around the shipped value), not priors.
FIELD_RANGES: dict[str, tuple[float, float]] = {
    "dt": (1e-4, 5e-3),
    "force_update_steps": (1, 50),
    "mass_kg": (0.1, 20.0),
    "body_length_m": (0.05, 2.0),
    "g": (9.7, 9.9),
    "water_density": (900.0, 1100.0),
    "water_viscosity": (1e-4, 1e-2),
    "drag_scale": (0.02, 10.0),
    "wave_drag_cd_max": (0.0, 100.0),
    "wave_drag_fr_hump": (0.05, 2.0),
    "added_mass_factor": (0.0, 5.0),
    "servo_stall_torque_nm": (0.05, 20.0),
    "servo_no_load_speed_rad_s": (0.5, 100.0),
    "servo_kp_nm_rad": (0.5, 500.0),
    "servo_armature_kgm2": (0.0, 1e-2),
    "servo_voltage_v": (3.0, 12.0),
    "servo_idle_current_a": (0.0, 0.5),
    "servo_no_load_current_a": (0.0, 3.0),
    "servo_gear_efficiency": (0.05, 1.0),
    "servo_slew_rad_s": (0.1, 100.0),
    "joint_limit_rad": (0.05, 1.6),
    "fin_span_m": (0.005, 0.5),
    "fin_semichord_m": (0.001, 0.2),
    "thrust_factor": (0.0, 10.0),
    "wagner_min_speed_m_s": (1e-3, 1.0),
    "wake_cycles_up": (0.05, 50.0),
    "wake_cycles_down": (0.05, 50.0),
    "wake_loss_up": (0.0, 2.0),
    "wake_loss_down": (0.0, 2.0),
    "wake_min_half_period_s": (1e-3, 1.0),
    "wake_max_half_period_s": (0.05, 10.0),
    "wake_arm_w_m_s": (0.0, 0.2),
    "electronics_idle_w": (0.0, 20.0),
    "bec_efficiency": (0.3, 1.0),
    "battery_ocv_v": (3.0, 30.0),
    "battery_r_ohm": (0.0, 2.0),
}
INTEGRATORS = tuple(MJCF_INTEGRATORS)  # the integrators load_model knows
IMU_KEYS = ("accel_bias_m_s2", "gyro_bias_rad_s")
_FIELDS = {f.name: f for f in fields(PlantParams)}
_DEFAULTS = PlantParams()


class PlantOverrides:
    """The validated content of an overrides file: `values` (PlantParams field -> value) and
    `imu` (IMU_KEYS -> 3 floats, possibly empty)."""

    def __init__(self, values: dict | None = None, imu: dict | None = None, source: str = "") -> None:
        self.values = dict(values or {})
        self.imu = {k: tuple(float(x) for x in v) for k, v in (imu or {}).items()}
        self.source = source

    def params(self, base: PlantParams | None = None) -> PlantParams:
        return (base or PlantParams()).replace(**self.values)


def _where(source: str, key: str) -> str:
    return f"{source}: {key}" if source else key


def check_value(name: str, value, source: str = ""):
    """The value for field `name`, checked (type, range); raises OverridesError."""
    if name not in _FIELDS:
        raise OverridesError(f"{_where(source, name)}: not a PlantParams field (docs/plant.md lists them)")
    default = getattr(_DEFAULTS, name)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise OverridesError(f"{_where(source, name)}: must be true or false, got {value!r}")
        return value
    if name == "integrator":
        if value not in INTEGRATORS:
            raise OverridesError(f"{_where(source, name)}: must be one of {', '.join(INTEGRATORS)}, got {value!r}")
        return value
    if name == "mjcf":
        if not isinstance(value, str) or not Path(value).is_file():
            raise OverridesError(f"{_where(source, name)}: must name an existing MJCF file, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise OverridesError(f"{_where(source, name)}: must be an integer, got {value!r}")
    else:  # float fields (servo_slew_rad_s: None by default, a float when set)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise OverridesError(f"{_where(source, name)}: must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise OverridesError(f"{_where(source, name)}: must be finite, got {value!r}")
    lo, hi = FIELD_RANGES[name]
    if not lo <= value <= hi:
        raise OverridesError(f"{_where(source, name)}: {value:g} is outside its range {lo:g}..{hi:g}")
    return value


def _check_imu(table, source: str) -> dict:
    if not isinstance(table, dict):
        raise OverridesError(f"{_where(source, 'imu')}: must be a table ([imu])")
    out = {}
    for key, v in table.items():
        if key not in IMU_KEYS:
            raise OverridesError(f"{_where(source, 'imu.' + key)}: unknown key (known: {', '.join(IMU_KEYS)})")
        ok = (isinstance(v, list) and len(v) == 3
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v))
        if not ok:
            raise OverridesError(f"{_where(source, 'imu.' + key)}: must be a list of 3 finite numbers, got {v!r}")
        limit = 2.0 * 9.80665 if key == "accel_bias_m_s2" else math.radians(250.0)
        if max(abs(x) for x in v) > limit:
            raise OverridesError(f"{_where(source, 'imu.' + key)}: beyond the sensor's full scale ({limit:.3g})")
        out[key] = tuple(float(x) for x in v)
    return out


def parse_overrides(text: str, source: str = "") -> PlantOverrides:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise OverridesError(f"{source or 'plant overrides'}: not valid TOML: {exc}") from None
    values, imu = {}, {}
    for key, v in doc.items():
        if key == "imu":
            imu = _check_imu(v, source)
        else:
            values[key] = check_value(key, v, source)
    return PlantOverrides(values, imu, source)


def load_overrides(path: str | Path) -> PlantOverrides:
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise OverridesError(f"plant overrides file {p} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise OverridesError(f"plant overrides file {p} cannot be read: {exc}") from None
    return parse_overrides(text, str(p))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(float(f"{v:.6g}"))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(float(x)) for x in v) + "]"
    return str(v)


def format_overrides(values: dict, imu: dict | None = None, comments: dict | None = None,
                     header: list[str] | None = None) -> str:
    """TOML text, one `field = value` line each (with an optional `# comment`), then [imu]."""
    comments = comments or {}
    lines = [f"# {h}" for h in (header or [])]
    for key, v in values.items():
        check_value(key, v)
        c = comments.get(key)
        lines.append(f"{key} = {_toml_value(v)}" + (f"  # {c}" if c else ""))
    if imu:
        lines += ["", "[imu]"]
        for key, v in imu.items():
            c = comments.get(key)
            lines.append(f"{key} = {_toml_value(v)}" + (f"  # {c}" if c else ""))
    return "\n".join(lines) + "\n"
