"""Driving an Emulator in process, without ports or pacing: a scripted host that sends frames
(encoded with pdfs_host.protocol) at chosen virtual times and decodes what comes back.

For the emulator's own tests, the determinism check and the speed benchmark: everything
runs in one thread in virtual time, so the same seed and script give the same bytes.
"""

from __future__ import annotations

import math

from pdfs_host.emulator.runner import Emulator
from pdfs_host.protocol import FrameDecoder, Hello, Mode, PosFix, StartTrial, decode_message


class InProcessHost:
    def __init__(self, emu: Emulator, decode: bool = True) -> None:
        self.emu = emu
        self.dec = FrameDecoder()
        self.seq = 0
        self.messages: list = []
        self.decode = decode          # False: the board's output is drained, not decoded

    def send(self, msg) -> None:
        self.emu.feed_host_bytes(msg.encode(self.seq))
        self.seq = (self.seq + 1) % 256

    def run(self, seconds: float, relay_fixes: bool = False) -> None:
        """Advances `seconds` of virtual time; with relay_fixes, sends the plant's pose as a
        POS_FIX every 20 ms (a host relaying a 50 Hz tracker, without its noise or latency)."""
        emu = self.emu
        end = emu.v_us + round(seconds * 1e6)
        last_fix = -math.inf
        while emu.v_us < end:
            # the chunks up to the next fix or the end run as one call (in C bursts where the
            # emulator allows them: Lockstep.step_chunks)
            n = 1
            if emu.bursts_allowed():
                while (emu.v_us + n * emu.chunk_us < end
                       and not (relay_fixes and (emu.v_us + n * emu.chunk_us) * 1e-6 - last_fix >= 0.02 - 1e-9)):
                    n += 1
            emu.step_chunks(n)
            if relay_fixes and emu.v_s - last_fix >= 0.02 - 1e-9:
                x, y, yaw = emu.plant.pose()
                self.send(PosFix(x_0p1mm=round(x * 1e4), y_0p1mm=round(y * 1e4),
                                 yaw_1e4rad=round(yaw * 1e4), age_ms=0))
                last_fix = emu.v_s
            out = emu.take_output()
            if out and self.decode:
                self.messages.extend(decode_message(f) for f in self.dec.feed(out))

    def of(self, cls) -> list:
        return [m for m in self.messages if isinstance(m, cls)]

    def start_open_loop(self, horizon_s: float = 3.0, freq_hz: float = 3.0, amp_deg: float = 25.0,
                        ahead_m: float = 1.0) -> tuple[float, float, float]:
        """HELLO, then START_TRIAL open-loop with a target `ahead_m` in front of the fish;
        returns the start pose (tank frame)."""
        self.send(Hello())
        self.run(0.1, relay_fixes=True)
        x0, y0, yaw0 = self.emu.plant.pose()
        tx, ty = x0 + ahead_m * math.cos(yaw0), y0 + ahead_m * math.sin(yaw0)
        self.send(StartTrial(mode=Mode.OPEN_LOOP, flags=0, target_x_mm=round(tx * 1000),
                             target_y_mm=round(ty * 1000), horizon_ms=round(horizon_s * 1000),
                             freq_mhz=round(freq_hz * 1000), amp_cdeg=round(amp_deg * 100), bias_cdeg=0))
        return x0, y0, yaw0
