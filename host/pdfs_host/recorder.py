"""Turns what the board sends (and what the host does) into trial-log rows, as they arrive.

One :class:`Recorder` per trial: it owns the log writer, unwraps the board's 32-bit
microsecond clock into ``board_t`` seconds (a board reset restarts it), stamps every row
with ``host_t`` (seconds since the recorder started) and writes cumulative ``link``
counters on request.
"""

from __future__ import annotations

import time
from typing import Callable

from pdfs_host.protocol import codes
from pdfs_host.protocol import messages as m
from pdfs_host.tracker import Fix
from pdfs_host.trial_log import OBS_NAMES, LogWriter

WRAP_US = 1 << 32


class BoardClock:
    """Unwraps ``t_us`` (u32, wraps every 71.6 min) into seconds; a jump back of less than
    half the range is a reset, not a wrap, and restarts the count."""

    def __init__(self) -> None:
        self._last: int | None = None
        self._wraps = 0

    def __call__(self, t_us: int) -> float:
        if self._last is not None and t_us < self._last:
            if self._last - t_us > WRAP_US // 2:
                self._wraps += 1
            else:
                self._wraps = 0
        self._last = t_us
        return (t_us + self._wraps * WRAP_US) / 1e6

    def reset(self) -> None:
        self._last = None
        self._wraps = 0


def message_row(msg: m.Message, seq: int) -> dict | None:
    """The log row of a device frame (without host_t/board_t)."""
    if isinstance(msg, m.Telemetry):
        return {
            "kind": "tel", "seq": seq, "t_us": msg.t_us, "tel_seq": msg.tel_seq,
            "accel_x": msg.accel[0], "accel_y": msg.accel[1], "accel_z": msg.accel[2],
            "gyro_x": msg.gyro[0], "gyro_y": msg.gyro[1], "gyro_z": msg.gyro[2],
            "bus_mv": msg.bus_mv, "current_0p1ma": msg.current_0p1ma, "power_mw": msg.power_mw,
            "setpoint0_cdeg": msg.setpoint_cdeg[0], "setpoint1_cdeg": msg.setpoint_cdeg[1],
            "setpoint2_cdeg": msg.setpoint_cdeg[2], "freq_mhz": msg.freq_mhz,
            "amp_cdeg": msg.amp_cdeg, "bias_cdeg": msg.bias_cdeg,
            "action0_x127": msg.action[0], "action1_x127": msg.action[1],
            "action2_x127": msg.action[2], "state": msg.state, "flags": msg.flags,
            "tel_dropped": msg.tel_dropped, "cycle": msg.cycle,
        }
    if isinstance(msg, m.Cycle):
        row = {"kind": "cycle", "seq": seq, "t_us": msg.t_us, "cycle": msg.cycle,
               "decided_by": msg.decided_by, "freq_mhz": msg.freq_mhz, "amp_cdeg": msg.amp_cdeg,
               "bias_cdeg": msg.bias_cdeg, "action0_x10000": msg.action[0],
               "action1_x10000": msg.action[1], "action2_x10000": msg.action[2]}
        for name, v in zip(OBS_NAMES, msg.obs):
            row[f"obs_{name}"] = float(v)
        return row
    if isinstance(msg, m.Event):
        return {"kind": "event", "seq": seq, "t_us": msg.t_us, "event": msg.code, "value": msg.value}
    if isinstance(msg, m.Nack):
        return {"kind": "reply", "seq": seq, "reply": "NACK", "req_type": msg.req_type,
                "req_seq": msg.req_seq, "error": msg.error, "detail": msg.detail}
    if isinstance(msg, (m.Ack, m.Info, m.ParamValue)):
        return {"kind": "reply", "seq": seq, "reply": codes.type_name(msg.TYPE),
                "req_type": msg.req_type, "req_seq": msg.req_seq}
    return None


class Recorder:
    def __init__(self, writer: LogWriter, clock: Callable[[], float] = time.monotonic) -> None:
        self.writer = writer
        self.clock = clock
        self.t0 = clock()
        self.board_clock = BoardClock()
        self.last_board_t: float | None = None
        self._link_base: tuple[int, int, int] | None = None

    def host_t(self, t: float | None = None) -> float:
        return round((self.clock() if t is None else t) - self.t0, 6)

    def frame(self, msg: m.Message, seq: int, host_t: float) -> dict | None:
        row = message_row(msg, seq)
        if row is None:
            return None
        if isinstance(msg, m.Event) and msg.code == codes.EventCode.BOOT:
            self.board_clock.reset()
        if "t_us" in row:
            row["board_t"] = self.board_clock(row["t_us"])
            self.last_board_t = row["board_t"]
        row["host_t"] = self.host_t(host_t)
        self.writer.write(row)
        return row

    def fix(self, fix: Fix) -> dict:
        row = {"kind": "fix", "host_t": self.host_t(fix.host_t), "fix_t": fix.t, "x_m": fix.x,
               "y_m": fix.y, "yaw_rad": fix.yaw}
        self.writer.write(row)
        return row

    def note(self, text: str) -> None:
        self.writer.write({"kind": "host", "host_t": self.host_t(), "note": text})

    def link(self, crc_errors: int, framing_errors: int, bad_messages: int) -> None:
        if self._link_base is None:
            self._link_base = (crc_errors, framing_errors, bad_messages)
        b = self._link_base
        self.writer.write({"kind": "link", "host_t": self.host_t(), "crc_errors": crc_errors - b[0],
                           "framing_errors": framing_errors - b[1], "bad_messages": bad_messages - b[2]})
