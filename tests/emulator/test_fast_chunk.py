"""The emulator's C coupling (fast_chunk.py, csrc/emu_chunk.c) against its oracle, the Python
coupling (EmulatorOptions.coupling="python"): the same scripted host, seed and faults must give
bitwise the same board bytes (as sent and as delivered through the link faults), the same trial
log (the host's own Recorder and CSV writer on the decoded frames, stamped in virtual time), the
same tracker fixes, fault counts and events, and the same plant truth at every chunk.

Bitwise, not to a tolerance: both paths do the same IEEE double operations in the same order
(the C unit is built without FMA contraction or fast-math), draw the IMU noise from the same
NumPy generator in the same order and hand the firmware the same float32 values.
"""

from __future__ import annotations

import math

import pytest

from pdfs_host.emulator import firmware_lib as fwl
from pdfs_host.emulator.faults import FaultSpec
from pdfs_host.emulator.inprocess import InProcessHost
from pdfs_host.emulator.lockstep import COUPLING_ENV
from pdfs_host.emulator.runner import Emulator, EmulatorOptions
from pdfs_host.emulator.tracker_out import TrackerOut, free_udp_port
from pdfs_host.errors import PdfsError
from pdfs_host.protocol import PosFix, decode_message
from pdfs_host.recorder import Recorder
from pdfs_host.trial_log import open_writer

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def library():
    return fwl.locate_library(quiet=False)


class _Capture(InProcessHost):
    """The scripted host, also keeping what the board delivered and the plant's truth after
    every chunk, and logging every frame through the host's Recorder at virtual time."""

    def __init__(self, emu, log_path):
        super().__init__(emu, decode=False)
        self.delivered = bytearray()
        self.truth: list = []
        self.writer = open_writer(log_path, {"test": "fast_chunk"})
        self.rec = Recorder(self.writer, clock=lambda: emu.v_s)

    def run(self, seconds, relay_fixes=False):
        emu = self.emu
        end = emu.v_us + round(seconds * 1e6)
        last_fix = -math.inf
        while emu.v_us < end:
            emu.step_chunk()
            p = emu.plant.plant
            self.truth.append((p.t, *p.pose().tolist(), p.energy_j, *p.joint_angles().tolist(),
                               *p.velocity_body().tolist()))
            if relay_fixes and emu.v_s - last_fix >= 0.02 - 1e-9:
                x, y, yaw = emu.plant.pose()
                self.send(PosFix(x_0p1mm=round(x * 1e4), y_0p1mm=round(y * 1e4),
                                 yaw_1e4rad=round(yaw * 1e4), age_ms=0))
                last_fix = emu.v_s
            out = emu.take_output()
            if out:
                self.delivered += out
                for f in self.dec.feed(out):
                    try:
                        msg = decode_message(f)
                    except Exception:   # noqa: BLE001 - a corrupted frame that passed the CRC is the link's
                        continue
                    self.rec.frame(msg, f.seq, emu.v_s)


class _BurstCapture(InProcessHost):
    """The scripted host as it is (its run() lets the emulator run the chunks between two fixes
    as one C burst where it may), keeping the delivered bytes, the decoded messages and the
    plant's truth at each fix it relays."""

    def __init__(self, emu, log_path):
        super().__init__(emu, decode=True)
        self.delivered = bytearray()
        self.truth: list = []
        self.log_path = log_path
        take = emu.take_output

        def take_output():
            out = take()
            self.delivered += out
            return out

        emu.take_output = take_output

    def send(self, msg):
        p = self.emu.plant.plant
        self.truth.append((self.emu.v_us, p.t, *p.pose().tolist(), p.energy_j, *p.joint_angles().tolist()))
        super().send(msg)


def _trial(library, tmp_path, coupling, *, flow=None, faults="", seed=7, seconds=2.5, bursts=False):
    cap_file = tmp_path / f"{coupling}.tx"
    events: list[str] = []
    emu = Emulator(EmulatorOptions(seed=seed, faults=FaultSpec.parse(faults), volatile_flash=True, library=library,
                                   flow=flow, tx_capture=cap_file, coupling=coupling), on_event=events.append)
    assert emu.coupling == coupling
    tracker = TrackerOut(emu.plant.tracker, f"udp://127.0.0.1:{free_udp_port()}")
    emu.attach_tracker(tracker)
    fixes: list = []
    send = tracker.update

    def update(t, pose):                 # the fixes as sent, kept for the comparison
        out = send(t, pose)
        fixes.extend(out)
        return out

    tracker.update = update
    host = (_BurstCapture if bursts else _Capture)(emu, tmp_path / f"{coupling}.csv")
    host.run(0.2)
    host.start_open_loop(horizon_s=seconds)
    host.run(seconds + 0.3, relay_fixes=True)
    if bursts:
        log = [repr(m) for m in host.messages]
    else:
        host.writer.close()
        log = (tmp_path / f"{coupling}.csv").read_text()
    # the snapshots without their wall clock
    snap = [{**tt, "start": {**tt["start"], "wall_s": None}, "end": tt["end"] and {**tt["end"], "wall_s": None}}
            for tt in emu.trial_truth]
    monitor = (emu.monitor.trial.started, emu.monitor.trial.ended, emu.monitor.stats.tx_frames)
    emu.close()                          # flushes the TX capture
    return {"tx": cap_file.read_bytes(), "delivered": bytes(host.delivered),
            "log": log, "truth": host.truth, "fixes": fixes,
            "events": events, "counts": emu.counts.as_dict(), "link_stats": emu.link_stats, "trial_truth": snap,
            "monitor": monitor}


def _same(library, tmp_path, **kw):
    a = _trial(library, tmp_path, "python", **kw)
    b = _trial(library, tmp_path, "c", **kw)
    assert len(a["tx"]) > 5_000 and a["monitor"][0] == 1          # a trial ran and the board talked
    assert a["truth"][-1][1] != a["truth"][0][1]                    # the fish moved
    for key in a:
        assert a[key] == b[key], f"the C coupling differs from the Python oracle in {key}"
    return a


@pytest.mark.parametrize("flow,faults", [(None, ""), ("inflow=0.05,gust=0.2:0.5", ""),
                                         ("lateral=0.2:0.05", "corrupt=2e-3,drop=1e-3")])
def test_bursts_of_chunks_are_bitwise_the_oracles(library, tmp_path, flow, faults):
    """The scripted host as it is: the C coupling runs the chunks between two fixes as one
    burst (Lockstep.step_chunks), the Python oracle one by one."""
    doc = _same(library, tmp_path, flow=flow, faults=faults, bursts=True)
    assert len(doc["truth"]) > 100 and len(doc["log"]) > 200


def test_step_chunks_runs_bursts_only_where_nothing_is_timed(library):
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=library, coupling="c"))
    assert emu.bursts_allowed()
    calls = []
    run = emu.fast.chunks
    emu.fast.chunks = lambda rx, n: calls.append(n) or run(rx, n)
    emu.step_chunks(40)
    assert emu.v_us == 40 * emu.chunk_us and calls and max(calls) > 1 and sum(calls) >= 40
    emu.close()
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=library, coupling="c",
                                   faults=FaultSpec.parse("reset=1.0")))
    assert not emu.bursts_allowed()
    emu.fast.chunks = lambda rx, n: pytest.fail("a burst with a timed fault configured")
    emu.step_chunks(10)
    assert emu.v_us == 10 * emu.chunk_us
    emu.close()


def test_still_water_trial_is_bitwise_the_oracles(library, tmp_path):
    doc = _same(library, tmp_path)
    assert doc["fixes"] and "kind" in doc["log"].splitlines()[0]


@pytest.mark.parametrize("flow", ["inflow=0.05", "lateral=0.2:0.05", "inflow=0.05,gust=0.2:0.5",
                                  "jet=0.5:1.0:0.15", "jet=0.5:1.0:0.15:1.2:0.3"])
def test_each_flow_kind_is_bitwise_the_oracles(library, tmp_path, flow):
    _same(library, tmp_path, flow=flow)


def test_link_faults_are_bitwise_the_oracles(library, tmp_path):
    doc = _same(library, tmp_path, faults="corrupt=2e-3,drop=1e-3", seed=11)
    assert doc["counts"]["corrupted_bytes_tx"] > 0 and doc["counts"]["dropped_bytes_rx"] > 0


@pytest.mark.parametrize("faults", ["imu_fail=0.6:0.4", "stall=0.5:0.3,reset=1.5", "fw_stall=0.8:1.2"])
def test_timed_faults_are_bitwise_the_oracles(library, tmp_path, faults):
    doc = _same(library, tmp_path, faults=faults, seconds=2.0)
    assert any("fault:" in e for e in doc["events"])


def test_the_imu_noise_comes_from_the_imu_models_seeded_stream(library):
    """The fast path's biases after a run are the oracle's ImuModel biases (the bias walk drew
    the same normals), and another seed gives other ones."""
    def run(coupling, seed):
        emu = Emulator(EmulatorOptions(seed=seed, volatile_flash=True, library=library, coupling=coupling))
        emu.run_for(1.0)
        m = emu.plant.imu_model
        out = (emu.fast.biases() if emu.fast else (m.accel_bias.tolist(), m.gyro_bias.tolist()))
        emu.close()
        return out

    assert run("c", 3) == run("python", 3)
    assert run("c", 3) != run("c", 4)


def test_the_coupling_is_chosen_by_option_or_environment(library, monkeypatch):
    monkeypatch.setenv(COUPLING_ENV, "python")
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=library))
    assert emu.coupling == "python" and emu.fast is None
    emu.close()
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=library, coupling="c"))
    assert emu.coupling == "c" and emu.fast is not None
    emu.close()
    monkeypatch.setenv(COUPLING_ENV, "cuda")
    with pytest.raises(PdfsError, match=r"PDFS_EMU_COUPLING='cuda' is not an emulator coupling") as exc:
        Emulator(EmulatorOptions(volatile_flash=True, library=library))
    assert "python" in exc.value.hint


def test_without_the_c_plant_the_python_coupling_runs_and_says_so(library, monkeypatch):
    monkeypatch.setenv("PDFS_PLANT_BACKEND", "python")
    events: list[str] = []
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=library, coupling="c"), on_event=events.append)
    assert emu.coupling == "python" and emu.fast is None and not emu.bursts_allowed()
    assert len(events) == 1 and "C coupling cannot run" in events[0] and "Python backend" in events[0]
    emu.run_for(0.1)
    assert emu.v_us == 100_000
    emu.close()


def test_the_port_loop_bursts_only_in_the_fast_regime_and_never_past_the_lookahead(library):
    import math as _m

    from pdfs_host.emulator.runner import RUNNER_BURST_CHUNKS
    from pdfs_host.protocol import Mode

    emu = Emulator(EmulatorOptions(volatile_flash=True, library=library, coupling="c"))
    emu.pacer.last_rx_us = 0
    assert emu._burst_len(_m.inf, paced=False) == RUNNER_BURST_CHUNKS == 4
    emu.v_us = 240_000                      # lookahead 250 ms: chunks may start at 240 and 245 ms
    assert emu._burst_len(_m.inf, paced=False) == 2
    assert emu._burst_len(_m.inf, paced=True) == 1 and emu._burst_len(1e6, paced=False) == 1
    emu.v_us = 0
    emu.monitor.trial.running, emu.monitor.trial.mode = True, int(Mode.HOST)
    assert emu._burst_len(_m.inf, paced=False) == 1   # CYCLE frames are sync points
    emu.close()
