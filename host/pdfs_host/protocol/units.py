"""Conversions between wire integers (protocol.md field units) and SI values.

IMU scales come from INFO (``accel_lsb_per_g``, ``gyro_lsb_per_dps_x10``), never constants.
"""

from __future__ import annotations

import math

from pdfs_core.spec import act_v1

G = 9.80665  # standard gravity for the MPU-6050's LSB/g scale


def accel_mps2(raw: int, accel_lsb_per_g: int) -> float:
    return raw / accel_lsb_per_g * G


def gyro_rads(raw: int, gyro_lsb_per_dps_x10: int) -> float:
    return raw / (gyro_lsb_per_dps_x10 / 10.0) * math.pi / 180.0


def cdeg_to_rad(v: int) -> float:
    return math.radians(v / 100.0)


def mhz_to_hz(v: int) -> float:
    return v / 1000.0


def action_i8_to_float(v: int) -> float:
    return v / 127.0


def action_i16_to_float(v: int) -> float:
    return v / 10000.0


def action_to_i16(a: float) -> int:
    a = max(-1.0, min(1.0, float(a)))
    return int(round(a * 10000))


def gait_to_wire(freq_hz: float, amp_deg: float, bias_deg: float = 0.0) -> tuple[int, int, int]:
    """(mHz, cdeg, cdeg): act_v1's wire units (pdfs_core.spec.act_v1.WIRE_SCALE)."""
    kf, ka, kb = act_v1.WIRE_SCALE
    return int(round(freq_hz * kf)), int(round(amp_deg * ka)), int(round(bias_deg * kb))


def pos_to_0p1mm(v_m: float) -> int:
    return int(round(v_m * 10000))


def yaw_to_1e4rad(yaw: float) -> int:
    """Wrap to (-pi, pi] and scale; pi*1e4 = 31416 fits an i16."""
    y = math.atan2(math.sin(yaw), math.cos(yaw))
    if y <= -math.pi:
        y += 2 * math.pi
    return int(round(y * 10000))
