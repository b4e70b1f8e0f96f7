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


def test_the_servo_record_holds_each_plant_step(tmp_path, monkeypatch):
    """PDFS_EMU_SERVO_RECORD=FILE (the replay check's aid, bench/plant_fit_replay_check.py): one
    CSV line per step with the time before it, the pulses, the setpoints they became and the
    pose and body velocity after it, flushed line by line (the emulator is ended by a signal)."""
    import csv

    from pdfs_host.emulator.plant_coupling import PlantCoupling

    rec = tmp_path / "steps.csv"
    monkeypatch.setenv("PDFS_EMU_SERVO_RECORD", str(rec))
    pc = PlantCoupling(seed=0)
    pulses = [(1500, 1603, 1397), (1500, 1706, 1294), (0, 1706, 1294)]
    for p in pulses:
        pc.step(p, pc.steps_for(5000))
    rows = list(csv.DictReader(rec.open()))
    assert len(rows) == 3 and [float(r["t"]) for r in rows] == pytest.approx([0.0, 0.005, 0.010])
    assert [int(float(rows[1][f"pulse{i}"])) for i in range(3)] == [1500, 1706, 1294]
    assert float(rows[1]["sp1"]) == pytest.approx(math.radians(206 / 10.3))
    assert float(rows[2]["sp0"]) == 0.0          # a disabled output: the servo holds its angle
    x, y, yaw = pc.pose()
    assert (float(rows[2]["x"]), float(rows[2]["y"]), float(rows[2]["yaw"])) == pytest.approx((x, y, yaw), abs=1e-8)
