"""The emulated fish's devices: servo pulse mapping, IMU mounting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdfs_host.emulator.devices import ImuMount, Servo, ServoBank


def test_servo_mapping_is_the_default_calibration():
    s = Servo()
    assert s.command(1500) == 0.0
    assert math.isclose(math.degrees(s.command(1500 + 103)), 10.0, rel_tol=1e-12)
    assert math.isclose(math.degrees(s.command(1500 - 463.5)), -45.0, rel_tol=1e-12)


def test_servo_holds_on_disabled_or_invalid_pulse():
    s = Servo()
    a = s.command(1706)
    assert s.command(0) == a              # output disabled: holds
    assert s.command(3000) == a           # outside the accepted window: ignored
    assert s.command(400) == a


def test_bank_maps_three_channels():
    bank = ServoBank()
    out = bank.setpoints([1500, 1603, 1397])
    assert np.allclose(np.degrees(out), [0.0, 10.0, -10.0])


def test_imu_mount_rotates_into_the_sensor_frame():
    ident = ImuMount()
    sf, w = ident.to_sensor([0.0, 0.0, 9.81], [0.0, 0.0, 1.0])
    assert np.allclose(sf, [0, 0, 9.81]) and np.allclose(w, [0, 0, 1])
    # sensor mounted yawed +90 deg: body x appears on sensor -y
    rz = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    sf, w = ImuMount(rotation=rz).to_sensor([1.0, 0.0, 9.81], [0.0, 0.0, 1.0])
    assert np.allclose(sf, [0.0, -1.0, 9.81]) and np.allclose(w, [0, 0, 1])
    with pytest.raises(ValueError):
        ImuMount(rotation=np.diag([1.0, 1.0, -1.0]))      # a reflection is not a mounting
