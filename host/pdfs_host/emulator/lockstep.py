"""The lockstep: the firmware's own C code (libpdfs_fw.so, sim HAL) and the reference plant
advance together in chunks of virtual time, with the sensor models, the link faults, the link
monitor and the tracker between them. No ports and no wall clock here: the host's bytes come
in through `feed_host_bytes`, the board's go out through `take_output` (runner.py serves ports
and paces this against the wall clock; inprocess.py drives it from a script).

One chunk (default 5 ms, one servo frame at the default 200 Hz):

1. timed faults whose trial time has come fire (fault_injection.py);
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
   to the output;
6. the tracker model produces the fixes that became available and sends them over UDP.

Steps 2-5 run in C by default (fast_chunk.py, csrc/emu_chunk.c: one call per chunk, the same
arithmetic); `EmulatorOptions.coupling = "python"` (or `PDFS_EMU_COUPLING=python`) runs them
here in Python, the oracle the C path is tested against (tests/emulator/test_fast_chunk.py).
Steps 1, 5's link faults and monitor, and 6 stay in Python on both paths.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pdfs_host.emulator import firmware_lib as fwl
from pdfs_host.emulator.fault_injection import FaultInjector
from pdfs_host.emulator.faults import FaultSpec
from pdfs_host.emulator.flash_lock import FlashLock, default_flash_path
from pdfs_host.emulator.monitor import LinkMonitor
from pdfs_host.emulator.pacing import DEFAULT_LOOKAHEAD_S
from pdfs_host.emulator.plant_coupling import START_POSE, PlantCoupling, derive_seed, load_plant_overrides
from pdfs_host.errors import PdfsError

DEFAULT_CHUNK_US = 5000
COUPLINGS = ("c", "python")
COUPLING_ENV = "PDFS_EMU_COUPLING"


def resolve_coupling(name: str | None) -> str:
    """The chunk's coupling: `name` if given, else $PDFS_EMU_COUPLING, else "c"."""
    chosen = name if name is not None else (os.environ.get(COUPLING_ENV) or "c")
    if chosen not in COUPLINGS:
        where = "EmulatorOptions.coupling" if name is not None else COUPLING_ENV
        raise PdfsError(f"{where}={chosen!r} is not an emulator coupling",
                        hint=f"use one of {', '.join(COUPLINGS)} (c: the fast path, python: the oracle)")
    return chosen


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
    coupling: str | None = None             # "c" | "python" (the oracle); None: $PDFS_EMU_COUPLING, else "c"


class Lockstep:
    """One emulated fish, firmware + plant + link, in virtual time only. The board's output
    collects in `take_output()`; subclasses route it elsewhere by overriding `_deliver`, and
    hear of the host's bytes and of the conversation through `_host_spoke` and `_on_notice`."""

    def __init__(self, options: EmulatorOptions, *, fw: fwl.FirmwareLib | None = None,
                 on_event: Callable[[str], None] | None = None) -> None:
        self.opt = options
        if not 1000 <= options.chunk_us <= 5000 or options.chunk_us % 1000:
            raise PdfsError(f"chunk of {options.chunk_us} us: must be 1..5 ms in whole ms")
        self.on_event = on_event or (lambda text: None)
        self._flash_lock: FlashLock | None = None
        flash = None
        if not options.volatile_flash:
            flash = Path(options.flash_path) if options.flash_path else default_flash_path()
            flash.parent.mkdir(parents=True, exist_ok=True)
            self._flash_lock = FlashLock(flash)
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
        overrides = load_plant_overrides(options.plant)
        self.plant = PlantCoupling(seed=options.seed, flow=options.flow, start_pose=options.start_pose,
                                   chunk_us=options.chunk_us, params=overrides.params() if overrides else None,
                                   imu_bias=overrides.imu if overrides else None)
        self.nsteps = self.plant.steps_for(options.chunk_us)
        self.chunk_us = options.chunk_us
        self.coupling = resolve_coupling(options.coupling)
        self.fast = None             # FastChunk when the C coupling runs
        if self.coupling == "c" and self.plant.recording:
            # the servo record is written by the Python coupling's plant step
            self.coupling = "python"
            self.on_event("PDFS_EMU_SERVO_RECORD is set: the Python coupling runs, so that every plant step is recorded")
        if self.coupling == "c":
            from pdfs_host.emulator.fast_chunk import FastChunk, FastChunkUnavailable

            try:
                self.fast = FastChunk(self.fw, self.plant, self.chunk_us, self.nsteps)
            except FastChunkUnavailable as exc:
                self.coupling = "python"
                self.on_event(f"the emulator's C coupling cannot run ({exc}): the Python coupling runs instead")
        self.monitor = LinkMonitor()
        self.faults = FaultInjector(options.faults, derive_seed(options.seed, "faults"), self.fw, self._event,
                                    self._board_reset)
        self.counts, self.link, self.timed = self.faults.counts, self.faults.link, self.faults.timed
        self.v_us = 0
        self._burst_row: list | None = None   # the chunk's plant truth while a C burst is replayed
        self._rx_pending = bytearray()
        self._inproc_out = bytearray()
        self.tracker = None          # TrackerOut, attached by attach_tracker
        self._capture = open(options.tx_capture, "wb") if options.tx_capture else None
        self.link_stats = {"board_tx_bytes": 0, "delivered_tx_bytes": 0, "host_rx_bytes": 0,
                           "fed_rx_bytes": 0, "host_overrun_bytes": 0}
        self.wall_started = time.monotonic()
        self.trial_truth: list[dict] = []   # the plant's truth at each trial's start and end (last 8)

    def attach_tracker(self, tracker_out) -> None:
        self.tracker = tracker_out

    # ------------------------------------------------------------------ host and board bytes
    def feed_host_bytes(self, data: bytes) -> None:
        """Bytes from the host, as if read from a port now."""
        if not data:
            return
        self.link_stats["host_rx_bytes"] += len(data)
        self._host_spoke()
        for notice in self.monitor.on_rx(data, self.v_s):
            self._notice(notice)
        self._rx_pending += self.link.process("rx", data, self.monitor.trial_time(self.v_s))
        if self.link.stalled:
            self.counts.stall_held_bytes_rx += len(data)

    def take_output(self) -> bytes:
        out = bytes(self._inproc_out)
        self._inproc_out.clear()
        return out

    def _deliver(self, data: bytes) -> None:
        self._inproc_out += data

    def _host_spoke(self) -> None:
        """Host bytes arrived at virtual time v_us (runner.py: the pacing's lookahead)."""

    def _on_notice(self, notice) -> None:
        """Every LinkMonitor notice after the lockstep's own handling (runner.py: sync points)."""

    @property
    def v_s(self) -> float:
        return self.v_us * 1e-6

    @property
    def rx_pending_bytes(self) -> int:
        """Host bytes read but not yet taken by the board's line."""
        return len(self._rx_pending)

    # ------------------------------------------------------------------ the lockstep chunk
    def step_chunk(self) -> None:
        self.faults.tick(self.v_us, self.monitor.trial_time(self.v_s), len(self._rx_pending))
        if self.fast is not None:
            n, tx = self.fast.chunk(bytes(self._rx_pending) if self._rx_pending and not self.link.stalled else None)
            if n:
                del self._rx_pending[:n]
                self.link_stats["fed_rx_bytes"] += n
            self.v_us += self.chunk_us
        else:
            tx = self._python_chunk()
        self._after_chunk(tx)

    def _python_chunk(self) -> bytes:
        """Steps 2-5 of a chunk in Python (the oracle of fast_chunk.py): the board's TX bytes."""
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
        return self.fw.uart_tx()

    # ------------------------------------------------------------------ bursts of chunks
    def bursts_allowed(self) -> bool:
        """Whether chunks may run in C bursts: the C coupling runs and nothing is timed (no
        timed faults: then between two chunks only the host's bytes could need Python, and
        those arrive between calls)."""
        return self.fast is not None and not self.opt.faults.timed and not self.link.stalled

    def step_chunks(self, n: int) -> None:
        """n chunks, the same as n `step_chunk` calls: where `bursts_allowed`, run by the C
        coupling in bursts (fast_chunk.FastChunk.chunks) and then, chunk by chunk at each
        chunk's virtual time and plant truth, through the monitor, the link faults and the
        tracker, as step_chunk does after each chunk."""
        if n <= 1 or not self.bursts_allowed():
            for _ in range(n):
                self.step_chunk()
            return
        from pdfs_host.emulator.fast_chunk import BURST_MAX, REC_RX_TAKEN, REC_STEPS

        left = n
        grouped = not self.link.alters("tx")
        while left > 0:
            rx = bytes(self._rx_pending) if self._rx_pending else None
            v0 = self.v_us
            k, tx = self.fast.chunks(rx, min(left, BURST_MAX))
            rows = self.fast.rec[:k].tolist()
            start = held = 0
            for i, row in enumerate(rows):
                self.v_us = v0 + (i + 1) * self.chunk_us
                self._burst_row = row[REC_STEPS:]
                end = int(row[0])
                if not grouped:
                    self._after_chunk(tx[start:end])
                    start = end
                    continue
                # no link fault alters the board's bytes: the monitor gets them when a frame
                # ends (a 0x00 in this chunk), at this chunk's time, as if fed chunk by chunk
                # (its decoder is byte-fed; frames and notices come at the same bytes)
                if end > start and tx.find(b"\x00", start, end) >= 0:
                    self._board_bytes_seen(tx[held:end])
                    held = end
                start = end
                self._tracker_step()
            if grouped and tx:
                if held < len(tx):
                    self._board_bytes_seen(tx[held:])
                self.link_stats["delivered_tx_bytes"] += len(tx)     # link.process("tx") is the identity
                self._deliver(tx)
            self._burst_row = None
            taken = int(rows[-1][REC_RX_TAKEN]) if rows else 0
            if taken:
                del self._rx_pending[:taken]
                self.link_stats["fed_rx_bytes"] += taken
            left -= k

    def _plant_truth(self) -> dict:
        row = self._burst_row
        return self.plant.truth() if row is None else self.plant.truth_from(*row)

    def _after_chunk(self, tx: bytes) -> None:
        """The board's bytes through the monitor and the link faults; the tracker's fixes."""
        if tx:
            self._board_bytes_seen(tx)
            delivered = self.link.process("tx", tx, self.monitor.trial_time(self.v_s))
            self.link_stats["delivered_tx_bytes"] += len(delivered)
            if delivered:
                self._deliver(delivered)
        self._tracker_step()

    def _board_bytes_seen(self, tx: bytes) -> None:
        """The board sent tx (counted, captured, read by the link monitor at v_s)."""
        self.link_stats["board_tx_bytes"] += len(tx)
        if self._capture is not None:
            self._capture.write(tx)
        for notice in self.monitor.on_tx(tx, self.v_s):
            self._notice(notice)

    def _tracker_step(self) -> None:
        tracker = self.tracker
        if tracker is None:
            return
        row = self._burst_row
        t = self.plant.t if row is None else self.plant.t_from(row[0])
        if tracker.due(t):           # between frames and releases the update does nothing
            pose = self.plant.pose() if row is None else self.plant.pose_from(row[1], row[2], row[3])
            for fix in tracker.update(t, pose):
                self.monitor.fix_sent(fix[1], fix[2], self.v_s)

    def run_for(self, seconds: float) -> None:
        """Advances `seconds` of virtual time without any pacing (in-process use)."""
        end = self.v_us + round(seconds * 1e6)
        self.step_chunks(-(-(end - self.v_us) // self.chunk_us))

    # ------------------------------------------------------------------ events and notices
    def _event(self, text: str) -> None:
        tt = self.monitor.trial_time(self.v_s)
        where = f"t={self.v_s:.3f} s" + ("" if tt is None else f", trial {tt:.3f} s")
        self.on_event(f"[{where}] {text}")

    def _board_reset(self) -> None:
        for notice in self.monitor.board_reset():
            self._notice(notice)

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
            self._event(f"trial ended (reason {notice.value})")
        elif notice.kind == "boot":
            self._event(f"board booted (reset reason {notice.value}, {fwl.RESET_REASONS.get(notice.value, '?')})")
        self._on_notice(notice)

    def _snapshot(self) -> dict:
        """The plant's truth now, with the wall clock and the bytes written to each port
        (trial speed and link use are measured between a trial's two snapshots)."""
        return {**self._plant_truth(), "virtual_s": round(self.v_s, 6),
                "wall_s": round(time.monotonic() - self.wall_started, 4),
                "port_written_bytes": self.port_written_bytes(),
                "board_tx_bytes": self.link_stats["board_tx_bytes"]}

    def port_written_bytes(self) -> dict:
        """Bytes each port took, by port name (none here: runner.py has ports)."""
        return {}

    def close(self) -> None:
        if self._capture is not None:
            self._capture.close()
            self._capture = None
        if self.tracker is not None:
            self.tracker.close()
        if self._flash_lock is not None:
            self._flash_lock.close()
            self._flash_lock = None
