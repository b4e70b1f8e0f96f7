"""The emulator's lockstep core, in process (no ports, no pacing): the real firmware library
against the real plant, driven by a scripted host at fixed virtual times."""

from __future__ import annotations

import math

import pytest

from pdfs_host.emulator import firmware_lib as fwl
from pdfs_host.emulator.faults import FaultSpec
from pdfs_host.emulator.inprocess import InProcessHost
from pdfs_host.emulator.runner import Emulator, EmulatorOptions
from pdfs_host.protocol import EventCode, Hello, Info, Telemetry

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def library():
    return fwl.locate_library(quiet=False)


def _emulator(library, seed=0, faults="", **kw) -> Emulator:
    return Emulator(EmulatorOptions(seed=seed, faults=FaultSpec.parse(faults), volatile_flash=True,
                                    library=library, **kw))


def test_boots_answers_hello_and_streams_telemetry(library):
    emu = _emulator(library)
    host = InProcessHost(emu)
    host.run(0.2)
    host.send(Hello())
    host.run(2.0)
    (info,) = host.of(Info)
    assert info.is_emulator and info.baud == emu.baud == fwl.DEFAULT_BAUD and info.spec_id == "obs_v1"
    boots = [e for e in host.messages if getattr(e, "code", None) == EventCode.BOOT]
    assert boots and boots[0].value == 0                       # power-on
    tel = host.of(Telemetry)
    assert 215 <= len(tel) <= 221                              # 100 Hz over 2.2 s
    seqs = [t.tel_seq for t in tel]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))   # nothing lost in process
    # the IMU model reads gravity on z at rest (specific force +g up), in counts
    az = sum(t.accel[2] for t in tel) / len(tel) / info.accel_lsb_per_g
    assert abs(az - 1.0) < 0.05


def test_link_budget_matches_protocol(library):
    emu = _emulator(library)
    host = InProcessHost(emu)
    host.run(3.0)
    bytes_per_s = emu.link_stats["board_tx_bytes"] / emu.v_s
    assert abs(bytes_per_s - 5500) < 120                       # 55 B x 100 Hz (protocol.md)


def test_same_seed_same_bytes_other_seed_other_bytes(library):
    def transcript(seed):
        emu = _emulator(library, seed=seed)
        out = bytearray()
        emu.run_for(0.1)
        emu.feed_host_bytes(Hello().encode(0))
        for _ in range(200):
            emu.step_chunk()
            out += emu.take_output()
        return bytes(out), emu.plant.pose()

    a, pa = transcript(4)
    b, pb = transcript(4)
    c, _ = transcript(5)
    assert a == b and tuple(pa) == tuple(pb)
    assert a != c                                              # sensor noise differs


def test_open_loop_trial_swims_forward_from_the_start_pose(library):
    emu = _emulator(library)
    host = InProcessHost(emu)
    host.run(0.2)
    x0, y0, yaw0 = host.start_open_loop()
    assert (round(x0, 3), round(y0, 3), round(yaw0, 3)) == (1.0, 0.5, 0.3)    # not the origin
    host.run(3.5, relay_fixes=True)
    ends = [e for e in host.messages if getattr(e, "code", None) == EventCode.TRIAL_ENDED]
    assert ends and ends[0].value == 0                         # horizon
    x, y, yaw = emu.plant.pose()
    fwd = (x - x0) * math.cos(yaw0) + (y - y0) * math.sin(yaw0)
    assert fwd > 0.1                                           # it swims head first
    # the servos did what the firmware's setpoints said (the fish's servos = default calibration)
    tel = [t for t in host.of(Telemetry) if t.state == 1]
    assert max(abs(s) for t in tel for s in t.setpoint_cdeg) > 1500
    assert emu.monitor.trial.started == 1 and emu.monitor.trial.ended == 1


def test_sensor_failure_ends_the_trial(library):
    emu = _emulator(library, faults="imu_fail=1")
    host = InProcessHost(emu)
    host.run(0.2)
    host.start_open_loop(horizon_s=5.0)
    host.run(2.0, relay_fixes=True)
    events = [(e.code, e.value) for e in host.messages if hasattr(e, "code") and hasattr(e, "value")]
    assert (EventCode.SENSOR_FAULT, 0) in events
    assert (EventCode.TRIAL_ENDED, 3) in events                # reason 3: IMU fault
    assert emu.counts.device_faults == 1
    (fired,) = emu.counts.events
    assert fired[2] == "imu_fail" and 1.0 <= fired[1] < 1.01


def test_board_reset_fault_reboots_with_reason_pin(library):
    emu = _emulator(library, faults="reset=1")
    host = InProcessHost(emu)
    host.run(0.2)
    host.start_open_loop(horizon_s=5.0)
    host.run(1.5, relay_fixes=True)
    boots = [e.value for e in host.messages if getattr(e, "code", None) == EventCode.BOOT]
    assert boots[-1] == 3 and emu.fw.reset_count(3) == 1 and emu.counts.resets == 1
    assert not emu.monitor.trial.running


def test_main_loop_stall_trips_the_watchdog(library):
    emu = _emulator(library, faults="fw_stall=0.5:3")
    host = InProcessHost(emu)
    host.run(0.2)
    host.start_open_loop(horizon_s=5.0)
    host.run(3.5, relay_fixes=True)
    boots = [e.value for e in host.messages if getattr(e, "code", None) == EventCode.BOOT]
    assert boots[-1] == 1 and emu.fw.reset_count(1) == 1     # watchdog


@pytest.mark.parametrize("fault, device, reason", [
    ("imu_hang=1", 0, 3), ("power_fail=1", 1, 4), ("power_hang=1", 1, 4)])
def test_sensor_faults_end_the_trial_and_never_block_the_loop(library, fault, device, reason):
    emu = _emulator(library, faults=fault)
    host = InProcessHost(emu)
    host.run(0.2)
    host.start_open_loop(horizon_s=5.0)
    host.run(2.5, relay_fixes=True)
    events = [(e.code, e.value) for e in host.messages if hasattr(e, "code") and hasattr(e, "value")]
    assert (EventCode.SENSOR_FAULT, device) in events and (EventCode.TRIAL_ENDED, reason) in events
    tel = host.of(Telemetry)
    seqs = [t.tel_seq for t in tel]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))     # sampling went on at 100 Hz
    assert len(tel) >= 275 and emu.fw.reset_count(1) == 0         # no watchdog: the loop never hung


def test_a_faulted_device_answers_again_after_its_duration(library):
    emu = _emulator(library, faults="imu_fail=0.5:0.5")
    host = InProcessHost(emu)
    host.run(0.2)
    host.start_open_loop(horizon_s=5.0)
    host.run(2.0, relay_fixes=True)
    assert emu.counts.device_faults == 1 and emu.counts.device_restores == 1
    late = [t for t in host.of(Telemetry)][-20:]
    assert all(t.accel[2] > 0.8 * 8192 for t in late)              # real readings again (gravity on z)


def test_a_cross_flow_jet_pushes_the_fish_sideways(library):
    def lateral(flow):
        emu = _emulator(library, flow=flow)
        host = InProcessHost(emu, decode=False)
        host.run(0.2)
        x0, y0, yaw0 = host.start_open_loop(horizon_s=4.0)
        host.run(3.0, relay_fixes=True)
        x, y, _ = emu.plant.pose()
        return -(x - x0) * math.sin(yaw0) + (y - y0) * math.cos(yaw0)   # to the fish's left

    still, jet = lateral(None), lateral("jet=0:10:0.15")
    assert jet - still > 0.1                                        # 0.15 m/s towards +y for 3 s
