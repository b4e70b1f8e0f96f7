"""How far virtual time may run ahead of the wall clock (co-simulation with a host that lives
in wall time).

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
    delivered (port_output.py; the loop in runner.py waits).

`Pacer.limit_us(now, v_us)` is the virtual time the loop may reach at wall time `now`; the
pacer learns of the host's bytes and of the conversation's sync points from the lockstep
(`host_spoke`, `on_notice`).
"""

from __future__ import annotations

import math

DEFAULT_LOOKAHEAD_S = 0.25
SYNC_TIMEOUT_S = 0.5          # a sync wait ends at the latest this long (virtual) after the CYCLE
REALTIME_SLIP_S = 0.2         # realtime mode re-anchors when it falls this far behind


class Pacer:
    def __init__(self, realtime: bool, lookahead_s: float, chunk_us: int) -> None:
        self.realtime, self.lookahead_s, self.chunk_us = realtime, lookahead_s, chunk_us
        self.last_rx_us = -10**12
        self._sync_until_us: int | None = None
        self._paced_anchor: tuple[float, int] | None = None
        self._rt_anchor: tuple[float, int] | None = None
        self.regime = "fast"
        self.realtime_slips = 0

    def host_spoke(self, v_us: int) -> None:
        """Bytes from the host were read at virtual time v_us."""
        self.last_rx_us = v_us

    def on_notice(self, notice, v_us: int) -> None:
        """A LinkMonitor notice: a host-mode CYCLE opens a sync wait, SET_ACTION or the trial's
        end closes it."""
        if notice.kind == "cycle_host":
            self._sync_until_us = v_us + round(SYNC_TIMEOUT_S * 1e6)
        elif notice.kind in ("set_action", "trial_ended"):
            self._sync_until_us = None

    def limit_us(self, now: float, v_us: int) -> float:
        """The virtual time the loop may reach at wall time `now` (sets `regime`)."""
        if self.realtime:
            self.regime = "realtime"
            if self._rt_anchor is None:
                self._rt_anchor = (now, v_us)
            limit = self._rt_anchor[1] + (now - self._rt_anchor[0]) * 1e6
            if limit - v_us > REALTIME_SLIP_S * 1e6:       # fell behind: do not burst to catch up
                self._rt_anchor = (now, v_us)
                self.realtime_slips += 1
                limit = v_us + self.chunk_us
            return limit
        if self._sync_until_us is not None and v_us >= self._sync_until_us:
            self._sync_until_us = None
        quiet = v_us - self.last_rx_us >= self.lookahead_s * 1e6
        if self._sync_until_us is None and not quiet:
            self._paced_anchor = None
            self.regime = "fast"
            return math.inf
        self.regime = "sync" if self._sync_until_us is not None else "paced"
        if self._paced_anchor is None:
            self._paced_anchor = (now, v_us)
        return self._paced_anchor[1] + (now - self._paced_anchor[0]) * 1e6
