"""What the emulator needs to know about the conversation on its UART, read with the host's
own protocol decoder (pdfs_host.protocol), never a second implementation of it.

The board's output is watched as the board sent it (before any injected fault): trial start
and end (EVENT TRIAL_STARTED / TRIAL_ENDED / BOOT, with the telemetry's TRIAL flag as a
fallback), the trial's mode, and the CYCLE frames of a host-mode trial (a point where the
board waits for the host's SET_ACTION: a co-simulation sync point, see runner.py). The
host's input is watched as the host sent it: SET_ACTION (ends a sync wait) and POS_FIX
(the fix relay's lag, matched to the fixes the emulated tracker sent).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

from pdfs_host.protocol import (EventCode, Flag, FrameDecoder, MessageError, Mode, MsgType,
                                decode_message)


@dataclass
class TrialState:
    running: bool = False
    mode: int | None = None
    start_v_s: float | None = None   # virtual time of the start
    started: int = 0                 # trials started since the emulator began
    ended: int = 0
    last_end_reason: int | None = None


@dataclass
class Notice:
    kind: str          # "trial_started" | "trial_ended" | "boot" | "cycle_host" | "set_action"
    value: int = 0     # trial_started: mode; trial_ended: end reason (-1 seen from telemetry, -2 reset); boot: reason


@dataclass
class MonitorStats:
    tx_frames: int = 0
    rx_frames: int = 0
    telemetry_frames: int = 0
    cycle_frames: int = 0
    boots: int = 0
    relay_lag_s: collections.deque = field(default_factory=lambda: collections.deque(maxlen=2000))


class LinkMonitor:
    # telemetry is 100 Hz; its state is read at 10 Hz (events carry the precise edges)
    TELEMETRY_EVERY = 10

    def __init__(self) -> None:
        self._tx = FrameDecoder()
        self._rx = FrameDecoder()
        self.trial = TrialState()
        self.stats = MonitorStats()
        self._tel_count = 0
        self._sent_fixes: collections.OrderedDict[tuple[int, int], float] = collections.OrderedDict()

    # -- board -> host ------------------------------------------------------------------
    def on_tx(self, data: bytes, v_s: float) -> list[Notice]:
        out: list[Notice] = []
        for frame in self._tx.feed(data):
            self.stats.tx_frames += 1
            t = frame.type
            if t == MsgType.TELEMETRY:
                self.stats.telemetry_frames += 1
                self._tel_count += 1
                if self._tel_count % self.TELEMETRY_EVERY:
                    continue
                msg = self._decode(frame)
                if msg is None:
                    continue
                in_trial = bool(msg.flags & Flag.TRIAL)
                if in_trial and not self.trial.running:
                    mode = Mode.HOST if msg.flags & Flag.MODE_HOST else (
                        Mode.ONBOARD if msg.flags & Flag.MODE_ONBOARD else Mode.OPEN_LOOP)
                    out.append(self._start(int(mode), v_s))
                elif not in_trial and self.trial.running:
                    out.append(self._end(-1))
            elif t == MsgType.EVENT:
                msg = self._decode(frame)
                if msg is None:
                    continue
                if msg.code == EventCode.TRIAL_STARTED:
                    if self.trial.running:      # a new trial without an end seen
                        out.append(self._end(-1))
                    out.append(self._start(int(msg.value), v_s))
                elif msg.code == EventCode.TRIAL_ENDED and self.trial.running:
                    out.append(self._end(int(msg.value)))
                elif msg.code == EventCode.BOOT:
                    self.stats.boots += 1
                    if self.trial.running:
                        out.append(self._end(-2))
                    out.append(Notice("boot", int(msg.value)))
            elif t == MsgType.CYCLE:
                self.stats.cycle_frames += 1
                if self.trial.running and self.trial.mode == Mode.HOST:
                    out.append(Notice("cycle_host"))
        return out

    def board_reset(self) -> list[Notice]:
        """The emulator reset the board: the trial, if any, is over; a partial frame is gone."""
        self._tx.reset()
        return [self._end(-2)] if self.trial.running else []

    # -- host -> board ------------------------------------------------------------------
    def on_rx(self, data: bytes, v_s: float) -> list[Notice]:
        out: list[Notice] = []
        for frame in self._rx.feed(data):
            self.stats.rx_frames += 1
            if frame.type == MsgType.SET_ACTION:
                out.append(Notice("set_action"))
            elif frame.type == MsgType.POS_FIX:
                msg = self._decode(frame)
                if msg is not None:
                    sent = self._match_fix(msg.x_0p1mm, msg.y_0p1mm)
                    if sent is not None:
                        self.stats.relay_lag_s.append(v_s - sent)
        return out

    def fix_sent(self, x_m: float, y_m: float, v_s: float) -> None:
        """The tracker sent a fix at virtual time v_s (for the relay-lag statistics)."""
        self._sent_fixes[(round(x_m * 1e4), round(y_m * 1e4))] = v_s
        while len(self._sent_fixes) > 500:
            self._sent_fixes.popitem(last=False)

    def _match_fix(self, x: int, y: int) -> float | None:
        # the host rounds the tracker's decimal text to 0.1 mm; allow one unit either way
        for dx in (0, -1, 1):
            for dy in (0, -1, 1):
                sent = self._sent_fixes.pop((x + dx, y + dy), None)
                if sent is not None:
                    return sent
        return None

    # -- helpers ------------------------------------------------------------------------
    def _start(self, mode: int, v_s: float) -> Notice:
        tr = self.trial
        tr.running, tr.mode, tr.start_v_s = True, mode, v_s
        tr.started += 1
        return Notice("trial_started", mode)

    def _end(self, reason: int) -> Notice:
        tr = self.trial
        tr.running = False
        tr.ended += 1
        tr.last_end_reason = reason
        return Notice("trial_ended", reason)

    @staticmethod
    def _decode(frame):
        try:
            return decode_message(frame)
        except MessageError:
            return None

    def trial_time(self, v_s: float) -> float | None:
        tr = self.trial
        if not tr.running or tr.start_v_s is None:
            return None
        return v_s - tr.start_v_s

    def relay_lag_summary(self) -> dict:
        lags = sorted(self.stats.relay_lag_s)
        if not lags:
            return {"fixes_relayed": 0}
        def q(p: float) -> float:
            return round(lags[min(len(lags) - 1, int(p * len(lags)))] * 1000.0, 2)
        return {"fixes_relayed": len(lags), "median_ms": q(0.5), "p95_ms": q(0.95), "max_ms": round(lags[-1] * 1000.0, 2)}
