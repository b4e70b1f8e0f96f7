"""The emulator's loop: the lockstep (lockstep.py) served to the ports the host opens and
paced against the wall clock (pacing.py).

Each turn of the loop reads what the host sent (at most RX_PENDING_MAX bytes ahead of the
board's line), asks the pacer how far virtual time may run now, writes what the ports take
(port_output.py), and then either runs lockstep chunks (one, or in the fast regime outside a
host-mode trial a burst of RUNNER_BURST_CHUNKS: Lockstep.step_chunks) or, where the pacing or the host's
backpressure holds it back, waits in select() on the ports until the next chunk is due or a
port is ready. The status (status.py) is written every STATUS_EVERY_S of wall time and at exit.
"""

from __future__ import annotations

import math
import select
import time
from typing import Callable

from pdfs_host.console import note
from pdfs_host.emulator import firmware_lib as fwl
from pdfs_host.emulator.lockstep import DEFAULT_CHUNK_US, EmulatorOptions, Lockstep
from pdfs_host.emulator.pacing import Pacer
from pdfs_host.emulator.port_output import RX_PENDING_MAX, PortOutput, port_name
from pdfs_host.emulator.status import STATUS_EVERY_S, status_doc, write_status_file
from pdfs_host.protocol import Mode

__all__ = ["DEFAULT_CHUNK_US", "Emulator", "EmulatorOptions", "print_event"]

RUNNER_BURST_CHUNKS = 4      # 20 ms of virtual time between two turns of the port loop (fast regime)


class Emulator(Lockstep):
    """One emulated fish: firmware + plant + link. Ports are attached with `attach_port`;
    without ports the board's output collects in `take_output()` (in-process use)."""

    def __init__(self, options: EmulatorOptions, *, fw: fwl.FirmwareLib | None = None,
                 on_event: Callable[[str], None] | None = None) -> None:
        super().__init__(options, fw=fw, on_event=on_event)
        self.pacer = Pacer(options.realtime, options.lookahead_s, self.chunk_us)
        self._outputs: list[PortOutput] = []
        self._inputs: list = []
        self.paced_wall_s = 0.0           # wall time spent waiting for the clock (paced/sync/realtime)
        self.backpressure_wall_s = 0.0    # wall time spent waiting for the host to read
        self.busy_wall_s = 0.0            # wall time spent in lockstep chunks
        self.wall_running_s = 0.0
        self.status_info: dict = {}
        self._last_status = 0.0

    @property
    def regime(self) -> str:
        return self.pacer.regime

    # ------------------------------------------------------------------ attachment
    def attach_port(self, port) -> None:
        """A PtyPort or TcpPort: read for host bytes, written with the board's output."""
        self._outputs.append(PortOutput(port))
        self._inputs.append(port)

    def _deliver(self, data: bytes) -> None:
        if self._outputs:
            for out in self._outputs:
                out.queue += data
        else:
            super()._deliver(data)

    def _host_spoke(self) -> None:
        self.pacer.host_spoke(self.v_us)

    def _on_notice(self, notice) -> None:
        self.pacer.on_notice(notice, self.v_us)

    def port_written_bytes(self) -> dict:
        return {port_name(o.port): o.written for o in self._outputs}

    # ------------------------------------------------------------------ ports
    def _pump_input(self) -> None:
        for port in self._inputs:
            room = RX_PENDING_MAX - len(self._rx_pending)
            if room <= 0:
                return
            data = port.read(room)
            if data:
                self.feed_host_bytes(data)

    def _flush_output(self, paced: bool) -> None:
        now = time.monotonic()
        for out in self._outputs:
            self.link_stats["host_overrun_bytes"] += out.flush_and_cap(now, paced)

    def _backpressured(self) -> bool:
        now = time.monotonic()
        return any(out.backpressure(now) for out in self._outputs)

    def _wait(self, wait: float) -> None:
        rfds = [p.fileno() for p in self._inputs if hasattr(p, "fileno")]
        for p in self._inputs:
            if hasattr(p, "filenos"):
                rfds.extend(p.filenos())
        wfds = [fd for o in self._outputs if o.queue for fd in [o.write_fd()] if fd is not None]
        try:
            select.select(rfds, wfds, [], wait)
        except InterruptedError:
            pass

    # ------------------------------------------------------------------ the loop
    def run(self, should_stop: Callable[[], bool], status_cb: Callable[[], None] | None = None) -> None:
        """Runs until should_stop() is true, serving the attached ports."""
        start = time.monotonic()
        while not should_stop():
            now = time.monotonic()
            self._pump_input()
            limit = self.pacer.limit_us(now, self.v_us)
            paced = self.pacer.regime != "fast"
            self._flush_output(paced)
            if self.v_us + self.chunk_us <= limit and (paced or not self._backpressured()):
                t0 = time.monotonic()
                self.step_chunks(self._burst_len(limit, paced))
                self._flush_output(paced)
                self.busy_wall_s += time.monotonic() - t0
            else:
                if math.isinf(limit):
                    wait = 0.005                     # backpressure: until the host reads
                else:
                    wait = min(0.05, max(0.0, (self.v_us + self.chunk_us - limit) * 1e-6))
                t0 = time.monotonic()
                self._wait(wait)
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

    def _burst_len(self, limit: float, paced: bool) -> int:
        """Chunks to run before the ports are served again: RUNNER_BURST_CHUNKS in the fast
        regime (the host's bytes then wait at most that much virtual time, a fraction of a
        millisecond of wall time, for the line) up to the lookahead's bound, one where the pacing holds virtual time to
        the wall clock or a host-mode trial runs (its CYCLE frames are sync points that must
        stop virtual time at once)."""
        if paced or not math.isinf(limit):
            return 1
        trial = self.monitor.trial
        if trial.running and trial.mode == Mode.HOST:
            return 1
        # never past the lookahead's bound: each chunk of the burst starts where the pacer
        # (Pacer.limit_us, the same expression) would still let it run fast
        pacer, n = self.pacer, 1
        while (n < RUNNER_BURST_CHUNKS
               and (self.v_us + n * self.chunk_us) - pacer.last_rx_us < pacer.lookahead_s * 1e6):
            n += 1
        return n

    # ------------------------------------------------------------------ status
    def status(self) -> dict:
        return status_doc(self)

    def write_status(self) -> None:
        if self._capture is not None:
            self._capture.flush()
        if self.opt.status_path is not None:
            write_status_file(self.opt.status_path, self.status())

    def close(self) -> None:
        super().close()
        for out in self._outputs:
            out.port.close()


def print_event(text: str) -> None:
    note(text, "pdfs emulate")
