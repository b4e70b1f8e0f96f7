"""The emulator's lockstep loop: the firmware's own C code (libpdfs_fw.so, sim HAL) and the
reference plant advance together in chunks of virtual time, and the UART bytes move between
the firmware's simulated UART and the ports the host opens.

One chunk (default 5 ms, one servo frame at the default 200 Hz):

1. timed faults whose trial time has come fire (faults.py);
2. the servo pulses latched at the last servo frame (`pdfs_sim_servo_us`) drive the plant
   over the chunk (causal: the plant never sees a pulse before the firmware produced it);
3. the sensor models get the plant's state at the chunk's end: IMU (plant imu_truth ->
   ImuModel -> mount) -> `pdfs_sim_set_imu`; power (mean over the chunk -> battery) ->
   `pdfs_sim_set_power`; the firmware's 100 Hz samples fall on chunk boundaries (boot and
   injected resets happen at chunk boundaries), so each reads the state at its own instant;
4. host bytes waiting for the line are offered to `pdfs_sim_uart_rx` (its line FIFO is
   finite and paced at the baud rate inside the sim HAL; what it does not take waits), and
   the firmware advances the chunk (`pdfs_sim_advance_us`);
5. the bytes that left the board's TX pin (`pdfs_sim_uart_tx`) go through the link faults
   to the ports (pty, TCP);
6. the tracker model produces the fixes that became available and sends them over UDP.

Virtual time and wall time (co-simulation with a host that lives in wall time):

- `--realtime`: virtual time follows the wall clock.
- fast (default): chunks run as fast as the CPU allows, with three bounds, because the
  host's own latencies are wall-clock time and would otherwise be stretched by the speed-up
  into virtual seconds the firmware would see:
  * LOOKAHEAD: virtual time may run at most `lookahead_s` (0.25 s) beyond the virtual time
    at which the last byte from the host was read. Beyond that the emulator paces itself to
    real time until the host speaks again. So a host that is merely slow (a GC pause, a busy
    core) costs at most 0.25 s of virtual silence, and the firmware's 1 s host-timeout
    failsafe trips only after at least 0.75 s of real silence. A host that is quiet (idle,
    or not connected) leaves the emulator running at real time, using little CPU.
  * SYNC POINTS: in a host-mode trial the board sends CYCLE at each decision and applies the
    host's SET_ACTION only if it arrives within host_action_window_ms (100 ms) of virtual
    time. From the moment a CYCLE leaves the board until the host's next SET_ACTION has
    been read, the emulator runs at real time, so the host's real reaction time, not a
    multiple of it, is what the board measures.
  * BACKPRESSURE: if the host reads the port more slowly than the board writes it, the
    emulator waits for the host rather than losing bytes that a real link would have
    delivered (a real board never outruns a host that keeps up at 1x). Only in the paced
    regimes (nobody reading) does a full port drop bytes, counted as host_overrun_bytes.

The status (counts, times, regime, trial, faults, link figures) is written as JSON to the
status file every 0.5 s of wall time and at exit.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import select
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pdfs_host.emulator import firmware_lib as fwl
from pdfs_host.emulator.faults import FaultCounts, FaultSpec, LinkFaults, TimedFaults
from pdfs_host.emulator.monitor import LinkMonitor
from pdfs_host.emulator.plant_coupling import START_POSE, PlantCoupling, derive_seed
from pdfs_host.errors import PdfsError

DEFAULT_CHUNK_US = 5000
DEFAULT_LOOKAHEAD_S = 0.25
SYNC_TIMEOUT_S = 0.5          # a sync wait ends at the latest this long (virtual) after the CYCLE
TX_QUEUE_SOFT = 4096          # fast mode: wait for the host to read beyond this
TX_QUEUE_CAP = 16384          # paced mode: bytes beyond this are lost (nobody reads)
RX_PENDING_MAX = 512          # host bytes read ahead of the board's line; the rest wait in the pty
REALTIME_SLIP_S = 0.2         # realtime mode re-anchors when it falls this far behind
STATUS_EVERY_S = 0.5

RESET_REASONS = {0: "power-on", 1: "watchdog", 2: "software", 3: "external pin", 4: "brown-out", 5: "unknown",
                 6: "CPU fault"}


SIM_FAULT_PC = 0x0800_0000  # the simulation has no program counter to record: the flash base stands in


def default_flash_path() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pdfs" / "emulator-flash.bin"


@dataclass
class EmulatorOptions:
    realtime: bool = False
    faults: FaultSpec = field(default_factory=FaultSpec)
    flow: str | None = None
    seed: int = 0
    flash_path: Path | None = None          # None: default_flash_path(); Path("") never
    volatile_flash: bool = False
    baud: int | None = None                 # None: the firmware build's rate
    chunk_us: int = DEFAULT_CHUNK_US
    lookahead_s: float = DEFAULT_LOOKAHEAD_S
    status_path: Path | None = None
    tx_capture: Path | None = None
    start_pose: tuple[float, float, float] = START_POSE
    library: Path | None = None             # None: located/built by firmware_lib
    plant: Path | None = None               # PlantParams overrides TOML (pdfs_plant.overrides)


class _Output:
    """Bytes for one port, written as the port accepts them.

    A port whose reader makes no progress for UNATTENDED_S of wall time (nobody has the pty
    open, or a client that stopped reading) is *unattended*: it exerts no backpressure and
    its queue is capped (bytes beyond are lost, counted as host_overrun_bytes), as a board's
    output into an unread port would be lost.
    """

    UNATTENDED_S = 0.1

    def __init__(self, port) -> None:
        self.port = port
        self.queue = bytearray()
        self.overrun = 0
        self.written = 0              # bytes the port took (what the host could read)
        self.last_progress = time.monotonic()

    def flush(self, now: float) -> None:
        while self.queue:
            n = self.port.write(bytes(self.queue[:65536]))
            if n <= 0:
                return
            del self.queue[:n]
            self.written += n
            self.last_progress = now
        self.last_progress = now

    def attended(self, now: float) -> bool:
        return now - self.last_progress < self.UNATTENDED_S

    def write_fd(self) -> int | None:
        fd = getattr(self.port, "write_fileno", None)
        return fd() if fd is not None else None


class Emulator:
    """One emulated fish: firmware + plant + link. Ports are attached with `attach_port`;
    without ports the board's output collects in `take_output()` (in-process use)."""

    def __init__(self, options: EmulatorOptions, *, fw: fwl.FirmwareLib | None = None,
                 on_event: Callable[[str], None] | None = None) -> None:
        self.opt = options
        if not 1000 <= options.chunk_us <= 5000 or options.chunk_us % 1000:
            raise PdfsError(f"chunk of {options.chunk_us} us: must be 1..5 ms in whole ms")
        self.on_event = on_event or (lambda text: None)
        self._flash_lock = None
        flash = None
        if not options.volatile_flash:
            flash = Path(options.flash_path) if options.flash_path else default_flash_path()
            flash.parent.mkdir(parents=True, exist_ok=True)
            self._flash_lock = _lock_flash(flash)
        self.flash_path = flash
        # a private copy: its own globals, and immune to a rebuild of the file while it runs
        self.fw = fw or fwl.FirmwareLib(options.library or fwl.locate_library(baud=options.baud, quiet=False),
                                        private_copy=True)
        self.fw.init(None if flash is None else str(flash), derive_seed(options.seed, "firmware") & 0xFFFFFFFF)
        self.baud = self.fw.uart_baud()
        if options.baud is not None and options.baud != self.baud:
            raise PdfsError(f"the firmware library runs its UART at {self.baud} baud, not {options.baud}",
                            hint=f"{self.fw.source_path} was built for {self.baud}; unset PDFS_FW_LIB or rebuild it "
                                 f"for --baud {options.baud}")
        overrides = _plant_overrides(options.plant)
        self.plant = PlantCoupling(seed=options.seed, flow=options.flow, start_pose=options.start_pose,
                                   chunk_us=options.chunk_us, params=overrides.params() if overrides else None,
                                   imu_bias=overrides.imu if overrides else None)
        self.nsteps = self.plant.steps_for(options.chunk_us)
        self.chunk_us = options.chunk_us
        self.counts = FaultCounts()
        self.link = LinkFaults(options.faults, derive_seed(options.seed, "faults"), self.counts)
        self.timed = TimedFaults(options.faults)
        self.monitor = LinkMonitor()
        self.v_us = 0
        self._stall_until_us: int | None = None
        self._rx_pending = bytearray()
        self._inproc_out = bytearray()
        self._outputs: list[_Output] = []
        self._inputs: list = []
        self.tracker = None          # TrackerOut, attached by attach_tracker
        self._capture = open(options.tx_capture, "wb") if options.tx_capture else None
        # co-simulation state
        self._last_rx_us = -10**12
        self._sync_until_us: int | None = None
        self._paced_anchor: tuple[float, int] | None = None
        self._rt_anchor: tuple[float, int] | None = None
        self.regime = "fast"
        self.link_stats = {"board_tx_bytes": 0, "delivered_tx_bytes": 0, "host_rx_bytes": 0,
                           "fed_rx_bytes": 0, "host_overrun_bytes": 0}
        self.realtime_slips = 0
        self.paced_wall_s = 0.0           # wall time spent waiting for the clock (paced/sync/realtime)
        self.backpressure_wall_s = 0.0    # wall time spent waiting for the host to read
        self.busy_wall_s = 0.0            # wall time spent in lockstep chunks
        self.wall_started = time.monotonic()
        self.wall_running_s = 0.0
        self.status_info: dict = {}
        self.trial_truth: list[dict] = []   # the plant's truth at each trial's start and end (last 8)
        self._last_status = 0.0

    # ------------------------------------------------------------------ attachment
    def attach_port(self, port) -> None:
        """A PtyPort or TcpPort: read for host bytes, written with the board's output."""
        self._outputs.append(_Output(port))
        self._inputs.append(port)

    def attach_tracker(self, tracker_out) -> None:
        self.tracker = tracker_out

    # ------------------------------------------------------------------ in-process use
    def feed_host_bytes(self, data: bytes) -> None:
        """Bytes from the host, as if read from a port now."""
        self._host_bytes(data)

    def take_output(self) -> bytes:
        out = bytes(self._inproc_out)
        self._inproc_out.clear()
        return out

    @property
    def v_s(self) -> float:
        return self.v_us * 1e-6

    # ------------------------------------------------------------------ the lockstep chunk
    def step_chunk(self) -> None:
        v_s = self.v_s
        tt = self.monitor.trial_time(v_s)
        if tt is not None:
            for fault in self.timed.due(tt):
                self._fire(fault, tt)
        for kind in self.timed.restores(v_s):
            self._restore(kind)
        if self._stall_until_us is not None and self.v_us >= self._stall_until_us:
            self._stall_until_us = None
            self.link.stalled = False
            self._event(f"fault: link stall over ({len(self._rx_pending)} held host bytes follow)")

        # the body moves first, under the pulses latched at the last servo frame (causal),
        # then the firmware runs the same interval seeing the sensors at its end: its 100 Hz
        # samples fall on chunk boundaries, so each reads the plant's state at its own instant
        pulses = self.fw.servo_us()
        self.plant.step(pulses, self.nsteps)
        sf, w, temp = self.plant.read_imu()
        self.fw.set_imu(sf, w, temp)
        bus_v, current = self.plant.power()
        self.fw.set_power(bus_v, current)

        if self._rx_pending and not self.link.stalled:
            n = self.fw.uart_rx(bytes(self._rx_pending))
            if n:
                del self._rx_pending[:n]
                self.link_stats["fed_rx_bytes"] += n

        self.fw.advance_us(self.chunk_us)
        self.v_us += self.chunk_us

        tx = self.fw.uart_tx()
        if tx:
            self.link_stats["board_tx_bytes"] += len(tx)
            if self._capture is not None:
                self._capture.write(tx)
            for notice in self.monitor.on_tx(tx, self.v_s):
                self._notice(notice)
            delivered = self.link.process("tx", tx, self.monitor.trial_time(self.v_s))
            self.link_stats["delivered_tx_bytes"] += len(delivered)
            if delivered:
                if self._outputs:
                    for out in self._outputs:
                        out.queue += delivered
                else:
                    self._inproc_out += delivered

        if self.tracker is not None:
            for fix in self.tracker.update(self.plant.t, self.plant.pose()):
                self.monitor.fix_sent(fix[1], fix[2], self.v_s)

    def run_for(self, seconds: float) -> None:
        """Advances `seconds` of virtual time without any pacing (in-process use)."""
        end = self.v_us + round(seconds * 1e6)
        while self.v_us < end:
            self.step_chunk()

    # ------------------------------------------------------------------ faults
    def _event(self, text: str) -> None:
        tt = self.monitor.trial_time(self.v_s)
        where = f"t={self.v_s:.3f} s" + ("" if tt is None else f", trial {tt:.3f} s")
        self.on_event(f"[{where}] {text}")

    def _fire(self, fault, tt: float) -> None:
        kind, dur = fault.kind, fault.duration
        self.counts.events.append((round(self.v_s, 6), round(tt, 6), kind, dur))
        if kind == "stall":
            self.link.stalled = True
            self._stall_until_us = self.v_us + round(dur * 1e6)
            self.counts.stalls += 1
            self._event(f"fault: link stall for {dur:g} s")
        elif kind in ("imu_fail", "imu_hang", "power_fail", "power_hang"):
            dev = fwl.DEV_IMU if kind.startswith("imu") else fwl.DEV_POWER
            mode = fwl.FAULT_NACK if kind.endswith("fail") else fwl.FAULT_HANG
            self.fw.fault_device(dev, mode)
            self.counts.device_faults += 1
            name = "MPU-6050" if dev == fwl.DEV_IMU else "power sensor"
            how = "stops answering (NACK)" if mode == fwl.FAULT_NACK else "holds the bus"
            self._event(f"fault: {name} {how}" + ("" if dur is None else f" for {dur:g} s"))
            if dur is not None:
                self.timed.schedule_restore(self.v_s + dur, "imu" if dev == fwl.DEV_IMU else "power")
        elif kind in ("reset", "brownout"):
            reason = 3 if kind == "reset" else 4
            self.fw.reset(reason)
            self.counts.resets += 1
            for notice in self.monitor.board_reset():
                self._notice(notice)
            self._event(f"fault: board reset (reason {reason}, {RESET_REASONS[reason]})")
        elif kind == "cpu_fault":
            self.fw.cpu_fault(3, SIM_FAULT_PC)
            self.counts.resets += 1
            for notice in self.monitor.board_reset():
                self._notice(notice)
            self._event("fault: the firmware takes a HardFault (recorded, board reset with reason 6)")
        elif kind == "fw_stall":
            self.fw.stall_ms(round(dur * 1000))
            self.counts.fw_stalls += 1
            self._event(f"fault: firmware main loop stalls for {dur:g} s")

    def _restore(self, kind: str) -> None:
        dev = fwl.DEV_IMU if kind == "imu" else fwl.DEV_POWER
        self.fw.fault_device(dev, fwl.FAULT_NONE)
        self.counts.device_restores += 1
        self._event(f"fault over: {'MPU-6050' if kind == 'imu' else 'power sensor'} answers again")

    def _notice(self, notice) -> None:
        if notice.kind == "trial_started":
            self.timed.arm()
            self.trial_truth.append({"mode": notice.value, "start": self._snapshot(), "end": None})
            del self.trial_truth[:-8]
            self._event(f"trial started (mode {notice.value})")
        elif notice.kind == "trial_ended":
            self.timed.disarm()
            if self.trial_truth and self.trial_truth[-1]["end"] is None:
                self.trial_truth[-1]["end"] = self._snapshot()
                self.trial_truth[-1]["end_reason"] = notice.value
            self._sync_until_us = None
            self._event(f"trial ended (reason {notice.value})")
        elif notice.kind == "boot":
            self._event(f"board booted (reset reason {notice.value}, {RESET_REASONS.get(notice.value, '?')})")
        elif notice.kind == "cycle_host":
            self._sync_until_us = self.v_us + round(SYNC_TIMEOUT_S * 1e6)
        elif notice.kind == "set_action":
            self._sync_until_us = None

    def _snapshot(self) -> dict:
        """The plant's truth now, with the wall clock and the bytes written to each port
        (trial speed and link use are measured between a trial's two snapshots)."""
        return {**self.plant.truth(), "virtual_s": round(self.v_s, 6),
                "wall_s": round(time.monotonic() - self.wall_started, 4),
                "port_written_bytes": {_port_name(o.port): o.written for o in self._outputs},
                "board_tx_bytes": self.link_stats["board_tx_bytes"]}

    # ------------------------------------------------------------------ host bytes
    def _host_bytes(self, data: bytes) -> None:
        if not data:
            return
        self.link_stats["host_rx_bytes"] += len(data)
        self._last_rx_us = self.v_us
        for notice in self.monitor.on_rx(data, self.v_s):
            self._notice(notice)
        self._rx_pending += self.link.process("rx", data, self.monitor.trial_time(self.v_s))
        if self.link.stalled:
            self.counts.stall_held_bytes_rx += len(data)

    def _pump_input(self) -> None:
        for port in self._inputs:
            room = RX_PENDING_MAX - len(self._rx_pending)
            if room <= 0:
                return
            data = port.read(room)
            if data:
                self._host_bytes(data)

    def _flush_output(self, paced: bool) -> None:
        now = time.monotonic()
        for out in self._outputs:
            out.flush(now)
            if len(out.queue) > TX_QUEUE_CAP and (paced or not out.attended(now)):
                lost = len(out.queue) - TX_QUEUE_CAP
                del out.queue[TX_QUEUE_CAP:]
                out.overrun += lost
                self.link_stats["host_overrun_bytes"] += lost

    def _backpressured(self) -> bool:
        now = time.monotonic()
        return any(len(out.queue) > TX_QUEUE_SOFT and out.attended(now) for out in self._outputs)

    # ------------------------------------------------------------------ pacing
    def _limit_us(self, now: float) -> float:
        """The virtual time the loop may reach at wall time `now`."""
        if self.opt.realtime:
            self.regime = "realtime"
            if self._rt_anchor is None:
                self._rt_anchor = (now, self.v_us)
            limit = self._rt_anchor[1] + (now - self._rt_anchor[0]) * 1e6
            if limit - self.v_us > REALTIME_SLIP_S * 1e6:       # fell behind: do not burst to catch up
                self._rt_anchor = (now, self.v_us)
                self.realtime_slips += 1
                limit = self.v_us + self.chunk_us
            return limit
        if self._sync_until_us is not None and self.v_us >= self._sync_until_us:
            self._sync_until_us = None
        quiet = self.v_us - self._last_rx_us >= self.opt.lookahead_s * 1e6
        if self._sync_until_us is None and not quiet:
            self._paced_anchor = None
            self.regime = "fast"
            return math.inf
        self.regime = "sync" if self._sync_until_us is not None else "paced"
        if self._paced_anchor is None:
            self._paced_anchor = (now, self.v_us)
        return self._paced_anchor[1] + (now - self._paced_anchor[0]) * 1e6

    def run(self, should_stop: Callable[[], bool], status_cb: Callable[[], None] | None = None) -> None:
        """Runs until should_stop() is true, serving the attached ports."""
        start = time.monotonic()
        while not should_stop():
            now = time.monotonic()
            self._pump_input()
            limit = self._limit_us(now)
            paced = self.regime != "fast"
            self._flush_output(paced)
            if self.v_us + self.chunk_us <= limit and (paced or not self._backpressured()):
                t0 = time.monotonic()
                self.step_chunk()
                self._flush_output(paced)
                self.busy_wall_s += time.monotonic() - t0
            else:
                if math.isinf(limit):
                    wait = 0.005                     # backpressure: until the host reads
                else:
                    wait = min(0.05, max(0.0, (self.v_us + self.chunk_us - limit) * 1e-6))
                rfds = [p.fileno() for p in self._inputs if hasattr(p, "fileno")]
                for p in self._inputs:
                    if hasattr(p, "filenos"):
                        rfds.extend(p.filenos())
                wfds = [fd for o in self._outputs if o.queue for fd in [o.write_fd()] if fd is not None]
                t0 = time.monotonic()
                try:
                    select.select(rfds, wfds, [], wait)
                except InterruptedError:
                    pass
                if paced:
                    self.paced_wall_s += time.monotonic() - t0
                else:
                    self.backpressure_wall_s += time.monotonic() - t0
            if now - self._last_status >= STATUS_EVERY_S:
                self._last_status = now
                self.wall_running_s = time.monotonic() - start
                if status_cb is not None:
                    status_cb()
        self.wall_running_s = time.monotonic() - start

    # ------------------------------------------------------------------ status
    def status(self) -> dict:
        resets = {RESET_REASONS[r]: self.fw.reset_count(r) for r in RESET_REASONS}
        tr = self.monitor.trial
        wall = self.wall_running_s
        doc = {
            "pid": os.getpid(),
            **self.status_info,
            "baud": self.baud,
            "flash": None if self.flash_path is None else str(self.flash_path),
            "seed": self.opt.seed,
            "faults_spec": self.opt.faults.text,
            "flow": self.opt.flow,
            "realtime": self.opt.realtime,
            "regime": self.regime,
            "chunk_ms": self.chunk_us / 1000,
            "lookahead_s": self.opt.lookahead_s,
            "virtual_s": round(self.v_s, 6),
            "wall_s": round(wall, 3),
            "x_realtime": round(self.v_s / wall, 3) if wall > 0 else None,
            "paced_wall_s": round(self.paced_wall_s, 3),
            "backpressure_wall_s": round(self.backpressure_wall_s, 3),
            "busy_wall_s": round(self.busy_wall_s, 3),
            "realtime_slips": self.realtime_slips,
            "trial": {"running": tr.running, "mode": tr.mode, "start_virtual_s": tr.start_v_s,
                      "started": tr.started, "ended": tr.ended, "last_end_reason": tr.last_end_reason},
            "faults": self.counts.as_dict(),
            "link": {**self.link_stats,
                     "tx_bytes_per_virtual_s": round(self.link_stats["board_tx_bytes"] / self.v_s, 2) if self.v_s > 0 else None,
                     "board_frames": self.monitor.stats.tx_frames,
                     "telemetry_frames": self.monitor.stats.telemetry_frames,
                     "host_frames": self.monitor.stats.rx_frames,
                     "rx_pending": len(self._rx_pending),
                     "port_written_bytes": {_port_name(o.port): o.written for o in self._outputs},
                     "last_host_rx_virtual_s": round(self._last_rx_us * 1e-6, 6) if self._last_rx_us >= 0 else None},
            "tracker": None if self.tracker is None else {"url": self.tracker.url, "fixes_sent": self.tracker.sent,
                                                          "send_errors": self.tracker.send_errors,
                                                          "relay_lag": self.monitor.relay_lag_summary()},
            "trial_truth": self.trial_truth,
            "resets": resets,
            "boots_seen": self.monitor.stats.boots,
            "plant": self.plant.truth(),
        }
        return doc

    def write_status(self) -> None:
        path = self.opt.status_path
        if self._capture is not None:
            self._capture.flush()
        if path is None:
            return
        tmp = Path(f"{path}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.status(), indent=1) + "\n")
        os.replace(tmp, path)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.close()
            self._capture = None
        if self.tracker is not None:
            self.tracker.close()
        for out in self._outputs:
            out.port.close()
        if self._flash_lock is not None:
            self._flash_lock.close()
            self._flash_lock = None


def _plant_overrides(path: Path | None):
    """The overrides file's content (PlantParams values, [imu] biases), or None."""
    if path is None:
        return None
    from pdfs_plant.overrides import OverridesError, load_overrides

    try:
        ov = load_overrides(path)
    except OverridesError as exc:
        raise PdfsError(f"--plant: {exc}", hint="docs/plant.md, 'Fitting the plant to a fish', lists the keys") from None
    dt = ov.values.get("dt")
    if dt is not None and abs(1e-3 / dt - round(1e-3 / dt)) > 1e-9:
        raise PdfsError(f"--plant: {path}: dt {dt:g} s does not divide the emulator's 1 ms chunks",
                        hint="use a dt of 1 ms / N, or leave dt out")
    return ov


def _port_name(port) -> str:
    return getattr(port, "path", None) or getattr(port, "url", "?")


def _lock_flash(flash: Path):
    lock = open(f"{flash}.lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.close()
        raise PdfsError(f"the flash file {flash} is in use by another emulator",
                        hint="stop that emulator, or give this one its own --flash FILE") from None
    return lock


def print_event(text: str) -> None:
    print(f"pdfs emulate: {text}", file=sys.stderr, flush=True)
