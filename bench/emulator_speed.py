"""Emulator speed and link use, with baselines measured in the same run.

    .venv/bin/python bench/emulator_speed.py [--json] [--runs N] [--seconds S]

Measures (medians over --runs repeats of --seconds of virtual time each):

- x_realtime: one fish, the emulator's lockstep loop (firmware library + reference plant +
  sensor models + link monitor + tracker to UDP) during an open-loop trial, in process
  (pdfs_host.emulator.inprocess: a scripted host relays the pose at 50 Hz), no pacing:
  virtual seconds per wall second, with the chunk's coupling in C (the default, fast_chunk.py).
  Target >= 60 (issue 15).
- x_realtime_python: the same loop with the Python coupling (coupling="python", the oracle
  and the old path), interleaved with the C runs; fast_vs_python = median of the per-pair
  ratios.
- baselines, same process, same chunking (5 ms), interleaved with the emulator runs:
  plant_alone_x (FishPlant.step with a 3 Hz travelling wave, nothing else), firmware_alone_x
  (the firmware library running an open-loop trial with the same fake sensor values every
  chunk, no plant); emulator_vs_plant = median of the per-pair ratios, and
  coupling_overhead_us_per_chunk = what the coupling adds per chunk on top of the plant.
- end to end: `pdfs emulate` and `pdfs trial --mode open-loop` as two processes on this
  machine (the host's latencies bound the emulator: docs/emulator.md, co-simulation):
  x_realtime_e2e = the trial's virtual duration / its wall duration (the emulator records
  both clocks and the bytes written to each port at each trial's start and end), the median of
  --e2e-runs trials (target >= 30), and x_realtime_e2e_python, the same with
  PDFS_EMU_COUPLING=python, run alternately with them; link_utilisation = bytes the emulator actually wrote to the pty per second
  of virtual time during the trial / (baud / 10) (8N1: 10 bit times per byte), and
  link_utilisation_idle = the same with no trial (telemetry only, no CYCLE frames).

- with --parts, chunk_parts for each coupling: the in-process loop's wall us per chunk and what
  each part of it costs (the loop's time less its time with that part replaced by a no-op: for
  the Python coupling the plant step, the IMU read and the firmware's advance; for the C one
  its whole C call (a burst of chunks); for both the tracker, the link monitor, the scripted host's fix relay and
  the fault layer).

The machine is shared: the JSON records the CPU count and the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for sub in ("core", "plant", "host", "training"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from pdfs_core.cpu_features import cpu_model  # noqa: E402
from pdfs_host.emulator import firmware_lib as fwl  # noqa: E402
from pdfs_host.emulator.inprocess import InProcessHost  # noqa: E402
from pdfs_host.emulator.runner import Emulator, EmulatorOptions  # noqa: E402
from pdfs_host.emulator.tracker_out import TrackerOut, free_udp_port  # noqa: E402

CHUNK_US = 5000


def plant_alone(seconds: float) -> float:
    from pdfs_plant import FishPlant

    p = FishPlant(seed=0)
    p.reset(pose=(1.0, 0.5, 0.3))
    sp = np.zeros(3)
    phase = -np.arange(3) * np.pi / 3
    n = round(seconds * 1e6 / CHUNK_US)
    t0 = time.perf_counter()
    for _ in range(n):
        sp[:] = np.radians(25.0) * np.sin(2 * np.pi * 3.0 * p.t + phase)
        p.step(sp, CHUNK_US // 1000)
    return seconds / (time.perf_counter() - t0)


def firmware_alone(lib: Path, seconds: float) -> float:
    from pdfs_host.protocol import Hello, Mode, PosFix, StartTrial

    fw = fwl.FirmwareLib(lib, private_copy=True)
    fw.init(None, 1)
    seq = 0

    def send(msg):
        nonlocal seq
        fw.uart_rx(msg.encode(seq))
        seq = (seq + 1) % 256

    send(Hello())
    send(StartTrial(mode=Mode.OPEN_LOOP, flags=0, target_x_mm=2000, target_y_mm=500, horizon_ms=120000,
                    freq_mhz=3000, amp_cdeg=2500, bias_cdeg=0))
    n = round(seconds * 1e6 / CHUNK_US)
    t0 = time.perf_counter()
    for i in range(n):
        fw.set_imu((0.0, 0.0, 9.81), (0.0, 0.0, 0.1), 24.0)
        fw.set_power(7.4, 0.8)
        if i % 4 == 0:
            send(PosFix(x_0p1mm=10000, y_0p1mm=5000, yaw_1e4rad=3000, age_ms=0))
        fw.servo_us()
        fw.advance_us(CHUNK_US)
        fw.uart_tx()
    dt = time.perf_counter() - t0
    fw.close()
    return seconds / dt


def emulator_inprocess(lib: Path, seconds: float, coupling: str = "c") -> float:
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=lib, chunk_us=CHUNK_US, coupling=coupling))
    if emu.coupling != coupling:
        raise SystemExit(f"bench: the emulator runs the {emu.coupling} coupling, not {coupling}")
    emu.attach_tracker(TrackerOut(emu.plant.tracker, f"udp://127.0.0.1:{free_udp_port()}"))
    host = InProcessHost(emu, decode=False)
    host.run(0.2)
    host.start_open_loop(horizon_s=seconds + 5.0)
    t0 = time.perf_counter()
    host.run(seconds, relay_fixes=True)
    dt = time.perf_counter() - t0
    if not emu.monitor.trial.running:
        raise SystemExit("bench: the open-loop trial did not run through the measurement")
    emu.close()
    return seconds / dt


def _inprocess_loop(lib: Path, coupling: str = "c"):
    """An emulator in an open-loop trial with its scripted host, warmed up (for --parts)."""
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=lib, chunk_us=CHUNK_US, coupling=coupling))
    emu.attach_tracker(TrackerOut(emu.plant.tracker, f"udp://127.0.0.1:{free_udp_port()}"))
    host = InProcessHost(emu, decode=False)
    host.run(0.2)
    host.start_open_loop(horizon_s=600.0)
    host.run(0.5, relay_fixes=True)
    return emu, host


# the parts of a chunk --parts replaces with a no-op, one at a time: (name, owner, attribute, stand-in),
# for each coupling
_SHARED_PARTS = [
    ("tracker", lambda emu, host: emu.tracker, "update", lambda orig: (lambda t, pose: [])),
    ("link_monitor", lambda emu, host: emu.monitor, "on_tx", lambda orig: (lambda data, v: [])),
    ("host_fix_relay", lambda emu, host: host, "send", lambda orig: (lambda msg: None)),
    ("fault_layer", lambda emu, host: emu.link, "process", lambda orig: (lambda d, data, t: data)),
]
PARTS = {
    "python": [
        ("plant_step", lambda emu, host: emu.plant.plant, "step", lambda orig: (lambda sp, n: None)),
        ("read_imu", lambda emu, host: emu.plant, "read_imu", lambda orig: (lambda r: (lambda: r))(orig())),
        ("firmware_advance", lambda emu, host: emu.fw, "advance_us", lambda orig: (lambda us: None)),
        *_SHARED_PARTS],
    # the C call as one part (plant, sensors, RX, firmware advance and TX of a burst of chunks;
    # the stand-in leaves the burst's record as it was: no bytes, the plant at rest)
    "c": [("c_chunks", lambda emu, host: emu.fast, "chunks", lambda orig: (lambda rx, n: (n, b""))), *_SHARED_PARTS],
}


def chunk_parts(lib: Path, seconds: float, runs: int, coupling: str) -> dict:
    """Wall us per 5 ms chunk of the in-process loop, and what each part costs: the loop's time
    less its time with that part replaced by a no-op (best of `runs`; the parts overlap through
    the caches, so the savings do not add up to the whole)."""
    def per_chunk(stub=None) -> float:
        best = math.inf
        for _ in range(runs):
            emu, host = _inprocess_loop(lib, coupling)
            if stub is not None:
                _, owner, attr, make = stub
                obj = owner(emu, host)
                setattr(obj, attr, make(getattr(obj, attr)))
            t0 = time.perf_counter()
            host.run(seconds, relay_fixes=True)
            best = min(best, (time.perf_counter() - t0) / (seconds * 1e6 / CHUNK_US) * 1e6)
            emu.close()
        return best

    full = per_chunk()
    return {"chunk_us": round(full, 1), "part_us": {p[0]: round(full - per_chunk(p), 1) for p in PARTS[coupling]}}


def _status(path: Path) -> dict:
    for _ in range(100):
        try:
            return json.loads(path.read_text())
        except (FileNotFoundError, ValueError):
            time.sleep(0.02)
    raise SystemExit(f"bench: no status file {path}")


def end_to_end(lib: Path, horizon: float, tmp: Path, coupling: str = "c") -> dict:
    env = dict(os.environ, PDFS_FW_LIB=str(lib), OMP_NUM_THREADS="1", PDFS_EMU_COUPLING=coupling)
    env["PYTHONPATH"] = os.pathsep.join([*(str(ROOT / d) for d in ("core", "plant", "host", "training")), env.get("PYTHONPATH", "")])
    port_file, status = tmp / "port", tmp / "status.json"
    emu = subprocess.Popen([sys.executable, "-m", "pdfs_host", "emulate", "--port-file", str(port_file),
                            "--status", str(status), "--volatile-flash", "--quiet"],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not port_file.exists():
            if emu.poll() is not None or time.monotonic() > deadline:
                raise SystemExit(f"bench: pdfs emulate did not start: {emu.stderr.read() if emu.poll() is not None else ''}")
            time.sleep(0.05)
        port = port_file.read_text().strip()
        # idle: telemetry only, read by a host that keeps the port open
        import serial

        with serial.Serial(port, 115200, timeout=0) as reader:
            reader.read(65536)
            a = _status(status)
            time.sleep(2.1)
            while reader.read(65536):
                pass
            b = _status(status)
        baud = a["baud"]
        written = lambda st: st["link"]["port_written_bytes"][port]  # noqa: E731
        idle_util = (written(b) - written(a)) / (b["virtual_s"] - a["virtual_s"]) / (baud / 10)

        log = tmp / "bench.csv"
        trial = subprocess.Popen([sys.executable, "-m", "pdfs_host", "trial", "--port", port, "--log", str(log),
                                  "--target", "1.0", "--horizon", str(horizon), "--mode", "open-loop",
                                  "--gait", "3,25", "--json"],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = trial.communicate()
        if trial.returncode != 0:
            raise SystemExit(f"bench: pdfs trial failed: {err.strip()}")
        deadline = time.monotonic() + 10
        while True:                        # the emulator's record of the trial: truth at start and end
            st = _status(status)
            tt = st["trial_truth"][-1] if st["trial_truth"] else None
            if tt is not None and tt["end"] is not None:
                break
            if time.monotonic() > deadline:
                raise SystemExit("bench: the emulator did not record the trial's end")
            time.sleep(0.1)
        s0, s1 = tt["start"], tt["end"]
        dv = s1["virtual_s"] - s0["virtual_s"]
        trial_util = (s1["port_written_bytes"][port] - s0["port_written_bytes"][port]) / dv / (baud / 10)
        summary = json.loads(out)
        return {"x_realtime_e2e": round(dv / (s1["wall_s"] - s0["wall_s"]), 2),
                "link_utilisation": round(trial_util, 4), "link_utilisation_idle": round(idle_util, 4),
                "baud": baud,
                "pty_bytes_per_virtual_s": round((s1["port_written_bytes"][port] - s0["port_written_bytes"][port]) / dv, 1),
                "e2e_trial_samples": summary["samples"], "e2e_lost_frames": summary["lost_frames"]}
    finally:
        emu.terminate()
        try:
            emu.wait(timeout=10)
        except subprocess.TimeoutExpired:
            emu.kill()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--runs", type=int, default=5, help="repeats of each measurement (median), default 5")
    ap.add_argument("--seconds", type=float, default=4.0, help="virtual seconds per run, default 4")
    ap.add_argument("--horizon", type=float, default=10.0, help="end-to-end trial horizon, s (default 10)")
    ap.add_argument("--e2e-runs", type=int, default=3,
                    help="end-to-end trials per coupling (median), alternating C and Python, default 3")
    ap.add_argument("--parts", action="store_true",
                    help="also measure what each part of a chunk costs (each replaced by a no-op in turn)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    lib = fwl.locate_library(quiet=False)
    # interleaved, so that each emulator run has its plant baseline under the same load
    plant, firmware, emulator, emulator_py = [], [], [], []
    for _ in range(args.runs):
        plant.append(plant_alone(args.seconds))
        emulator.append(emulator_inprocess(lib, args.seconds))
        emulator_py.append(emulator_inprocess(lib, args.seconds, "python"))
        firmware.append(firmware_alone(lib, args.seconds))
    ratios = [e / p for e, p in zip(emulator, plant)]
    # wall time per 5 ms chunk that the coupling adds on top of the plant (firmware, sensors,
    # link monitor, tracker, ctypes), from the same pairs
    overhead_us = [(1.0 / e - 1.0 / p) * CHUNK_US for e, p in zip(emulator, plant)]
    e2e_c, e2e_py = [], []
    for _ in range(args.e2e_runs):
        for coupling, runs in (("c", e2e_c), ("python", e2e_py)):
            with tempfile.TemporaryDirectory(prefix="pdfs-bench-") as tmp:
                runs.append(end_to_end(lib, args.horizon, Path(tmp), coupling))
    xs = [r["x_realtime_e2e"] for r in e2e_c]
    e2e = dict(sorted(e2e_c, key=lambda r: r["x_realtime_e2e"])[len(e2e_c) // 2])   # the median run's figures
    e2e["x_realtime_e2e"] = round(statistics.median(xs), 2)
    e2e["x_realtime_e2e_runs"] = xs
    e2e["x_realtime_e2e_python"] = round(statistics.median(r["x_realtime_e2e"] for r in e2e_py), 2)
    e2e["x_realtime_e2e_python_runs"] = [r["x_realtime_e2e"] for r in e2e_py]
    e2e["e2e_fast_vs_python"] = round(statistics.median(c["x_realtime_e2e"] / p["x_realtime_e2e"]
                                                        for c, p in zip(e2e_c, e2e_py)), 3)
    x = statistics.median(emulator)
    doc = {
        "x_realtime": round(x, 2),
        "x_realtime_runs": [round(v, 2) for v in emulator],
        "x_realtime_python": round(statistics.median(emulator_py), 2),
        "x_realtime_python_runs": [round(v, 2) for v in emulator_py],
        "fast_vs_python": round(statistics.median(c / p for c, p in zip(emulator, emulator_py)), 3),
        "plant_alone_x": round(statistics.median(plant), 2),
        "firmware_alone_x": round(statistics.median(firmware), 1),
        "emulator_vs_plant": round(statistics.median(ratios), 3),
        "coupling_overhead_us_per_chunk": round(statistics.median(overhead_us), 1),
        **e2e,
        "protocol_md_telemetry_utilisation": round(55 * 100 / (e2e["baud"] / 10), 4),
        "runs": args.runs, "seconds_per_run": args.seconds, "chunk_ms": CHUNK_US / 1000,
        "cpu": cpu_model(), "cpus": os.cpu_count(), "loadavg_before": [round(v, 2) for v in load_before],
        "loadavg_after": [round(v, 2) for v in os.getloadavg()],
        "command": "bench/emulator_speed.py " + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    if args.parts:
        doc["chunk_parts"] = {c: chunk_parts(lib, min(args.seconds, 3.0), 3, c) for c in ("c", "python")}
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        print(f"x_realtime (one fish, in process)  {doc['x_realtime']:8.2f}   runs {doc['x_realtime_runs']}")
        print(f"  the Python coupling (old path)   {doc['x_realtime_python']:8.2f}   runs {doc['x_realtime_python_runs']}; "
              f"C / Python {doc['fast_vs_python']:.3f}")
        print(f"plant alone                        {doc['plant_alone_x']:8.2f}   (emulator/plant {doc['emulator_vs_plant']:.3f}, "
              f"coupling {doc['coupling_overhead_us_per_chunk']:.0f} us per 5 ms chunk)")
        print(f"firmware alone                     {doc['firmware_alone_x']:8.1f}")
        print(f"x_realtime end to end (+ pdfs trial){doc['x_realtime_e2e']:8.2f}   runs {doc['x_realtime_e2e_runs']}")
        print(f"  the Python coupling (old path)   {doc['x_realtime_e2e_python']:8.2f}   runs "
              f"{doc['x_realtime_e2e_python_runs']}; C / Python {doc['e2e_fast_vs_python']:.3f}")
        print(f"link_utilisation in a trial        {doc['link_utilisation']:8.4f}   "
              f"({doc['pty_bytes_per_virtual_s']} B per virtual s at {doc['baud']} baud)")
        print(f"link_utilisation idle (telemetry)  {doc['link_utilisation_idle']:8.4f}   "
              f"(protocol.md: {doc['protocol_md_telemetry_utilisation']:.4f})")
        if "chunk_parts" in doc:
            for c, cp in doc["chunk_parts"].items():
                print(f"in-process chunk, {c:6s} coupling  {cp['chunk_us']:8.1f} us; each part: " +
                      ", ".join(f"{k} {v:.1f}" for k, v in cp["part_us"].items()))
        print(f"load average before/after          {doc['loadavg_before']} / {doc['loadavg_after']} on {doc['cpus']} CPUs")
        print(f"command: .venv/bin/python {doc['command']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
